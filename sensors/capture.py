"""One stereo frame of a scenario camera: render both views, form the images a camera
delivers, and (only when asked) the ground truth that goes with them.

:class:`StereoCapturer` keeps what lasts across frames of one camera (the rasterizer, the
scene meshes, the dust on the lens, the raindrops) so a sequence of frames uploads only
what changed; every draw comes from the ``numpy.random.Generator`` passed per frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from render.geometry import SceneGeometry, image_window
from render.lights import LightRig, light_rig
from render.meshes import build_scene, update_scene
from render.raster import Rasterizer, copy_window
from scenes.world import CameraSpec, WorldState, world_after
from sensors.camera import PinholeCamera
from sensors.exposure import check_radiance, exposure_time
from sensors.imaging import form_image, radiance_needed
from sensors.lens_dust import (
    GatheringLens,
    LensDust,
    camera_dust_dose,
    combine_velocity_world_mps,
    lens_dirt_count,
    lens_dirt_seed,
)
from sensors.motion_blur import (
    MotionFrame,
    RadianceMean,
    subframe_offsets,
    velocity_blur_reading,
)
from sensors.rain import Raindrops
from sensors.stereo import StereoCamera, disparity_from_depth

#: Ground truth a capture can add to the two images.
TRUTH_LAYERS = ("depth", "labels", "disparity")

#: The motion-blur methods (``scenes.imaging.MotionBlurSpec.method``) that blur.
BLUR_METHODS = ("subframes", "velocity")

#: The window a view is limited to when a render needs only the other view of the pair
#: (chosen: one pixel, the least a window may hold; the pair still fits one shadow map).
_ONE_PIXEL = (slice(0, 1), slice(0, 1))
#: How far beyond the pixels a view forms (and meters) the ``velocity`` blur's render
#: reaches, px (chosen: more than the image motion of the field presets' shaking auger
#: over their exposures; a blur that reads farther is rendered again whole).
VELOCITY_WINDOW_MARGIN_PX = 12


def _grown(
    window: tuple[slice, slice] | None, margin_px: int, shape: tuple[int, int]
) -> tuple[slice, slice] | None:
    """``window`` grown by ``margin_px`` on every side within an image of ``shape``
    (None = the whole image stays None)."""
    if window is None:
        return None
    rows, cols = window
    return (
        slice(max(0, rows.start - margin_px), min(shape[0], rows.stop + margin_px)),
        slice(max(0, cols.start - margin_px), min(shape[1], cols.stop + margin_px)),
    )


def _within(inner: tuple[slice, slice], outer: tuple[slice, slice]) -> bool:
    """Whether the pixels of ``inner`` all lie in ``outer``."""
    return all(o.start <= i.start and i.stop <= o.stop for i, o in zip(inner, outer, strict=True))


@dataclass(frozen=True, eq=False)
class StereoCapture:
    """A formed stereo frame and the ground truth asked for.

    Attributes
    ----------
    rig:
        The rectified rig at its pose in the frame's world.
    left, right:
        (H, W, 3) uint8 RGB images as the cameras deliver them.
    exposure_s:
        (left, right) exposure times, s.
    depth_left_m, depth_right_m:
        (H, W) float32 depth along each optical axis, m, NaN = no hit (None unless
        ``"depth"`` or ``"disparity"`` was asked for).
    labels_left:
        (H, W) uint8 :class:`render.Label` ids of the left view (None unless asked for).
    disparity_px:
        (H, W) float32 ground-truth left disparity f·B/Z, px, NaN where there is no hit or
        the right camera cannot see the point (None unless asked for).
    windows:
        (left, right): the pixels formed in each view as (rows, columns) slices, None =
        all; the images are 0 outside them. Truth layers hold the pixels rendered (these
        and the exposure meter's; NaN depth and SKY labels elsewhere).
    """

    rig: StereoCamera
    left: np.ndarray
    right: np.ndarray
    exposure_s: tuple[float, float]
    depth_left_m: np.ndarray | None = None
    depth_right_m: np.ndarray | None = None
    labels_left: np.ndarray | None = None
    disparity_px: np.ndarray | None = None
    windows: tuple[tuple[slice, slice] | None, tuple[slice, slice] | None] = (None, None)


def sun_on_lens(rig: LightRig, T_world_cam: np.ndarray) -> np.ndarray:
    """(3,) float64 direct sunlight falling on a lens at pose ``T_world_cam``, renderer
    units: the sun's irradiance in ``rig`` (:func:`render.light_rig` of the world) times
    the cosine between the optical axis and the sun (zero when the sun is behind the
    lens, below the horizon, or off)."""
    sun = np.asarray(rig.sun_rgb, dtype=np.float64)
    axis = np.asarray(T_world_cam, dtype=np.float64)[:3, 2]
    cos = float(axis @ np.asarray(rig.sun_direction_world, dtype=np.float64))
    return sun * max(cos, 0.0)


def cart_roi_mask(world: WorldState, camera: PinholeCamera) -> np.ndarray | None:
    """(H, W) bool image region of the cart's interior, from the vehicle state alone (the
    rim rectangle and the floor's footprint projected into the image); None when any
    corner lies behind the camera (the metering then falls back to the full image)."""
    import cv2

    cart = world.cart
    hx, hy = 0.5 * cart.length_m, 0.5 * cart.width_m
    corners = np.array(
        [(sx * hx, sy * hy, z) for z in (0.0, cart.rim_z_m) for sx in (-1, 1) for sy in (-1, 1)]
    )
    T = np.asarray(world.T_world_cart, dtype=np.float64)
    uv, z = camera.project(corners @ T[:3, :3].T + T[:3, 3])
    if not np.all(z > 0.0):
        return None
    hull = cv2.convexHull(np.round(uv).astype(np.int32))
    mask = np.zeros((camera.height, camera.width), dtype=np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    return mask.astype(bool)


class StereoCapturer:
    """Captures frames of one stereo camera spec (``spec.baseline_m`` > 0).

    Parameters
    ----------
    spec:
        The scenario camera.
    base_dir:
        Folder that relative mesh paths of the scenario resolve against.
    raster:
        A rasterizer to share (default: a new one).
    """

    def __init__(
        self,
        spec: CameraSpec,
        *,
        base_dir: Path | None = None,
        raster: Rasterizer | None = None,
    ) -> None:
        if not spec.baseline_m > 0.0:
            raise ValueError(
                f"camera {spec.name!r}: baseline_m must be > 0 m for a stereo capture, "
                f"got {spec.baseline_m!r}"
            )
        self.spec = spec
        self._base_dir = base_dir
        self._raster = raster if raster is not None else Rasterizer()
        self._scene: SceneGeometry | None = None
        self._dust: tuple[LensDust, LensDust] | None = None
        self._rain: tuple[Raindrops, Raindrops] | None = None
        self._rain_t_s: float | None = None
        # Per lens: the world seed its dirt is drawn for, and the lens gathering it.
        self._dirt: dict[int, tuple[int, GatheringLens]] = {}
        #: Captures whose velocity blur read past its render window and were rendered again.
        self.velocity_rerenders = 0

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the images, px."""
        return (self.spec.height_px, self.spec.width_px)

    def _lens(
        self, t_s: float, rng: np.random.Generator
    ) -> tuple[tuple[LensDust, LensDust] | None, tuple[Raindrops, Raindrops] | None]:
        imaging = self.spec.imaging
        if self._dust is None and imaging.dust.count > 0:
            self._dust = (
                LensDust.sample(imaging.dust, self.shape, rng),
                LensDust.sample(imaging.dust, self.shape, rng),
            )
        if imaging.rain.count > 0:
            if self._rain is None:
                self._rain = (
                    Raindrops.sample(imaging.rain, self.shape, rng),
                    Raindrops.sample(imaging.rain, self.shape, rng),
                )
            elif self._rain_t_s is not None and t_s > self._rain_t_s:
                dt = t_s - self._rain_t_s
                self._rain = (self._rain[0].advance(dt, rng), self._rain[1].advance(dt, rng))
            self._rain_t_s = t_s
        return self._dust, self._rain

    def _with_dirt(
        self, world: WorldState, rig: StereoCamera, dust: tuple[LensDust, LensDust] | None
    ) -> tuple[LensDust | None, LensDust | None] | None:
        """``dust`` (the lenses' own) with the dirt the rising dust has left on each lens
        by ``world.t_s`` (:func:`sensors.lens_dust.camera_dust_dose` at the middle of the
        rig, times the plume's ``lens_dirt_per_dose``; the first that many particles of
        each lens's own dirt sequence, so dirt only accumulates). Unchanged without a
        plume or dirt.

        The dose is taken along the rig's nominal path: the middle of the rig at t = 0
        (:func:`scenes.world.world_after` back to it) carried at the combine's velocity,
        the same straight line at every time, so the dose only grows (the terrain's
        heave and the auger's shaking, centimetres in a plume metres across, are left
        out of the path)."""
        plume = world.plume
        if plume is None or plume.spec.lens_dirt_per_dose <= 0.0:
            return dust
        # One dose for the pair, at the rig's middle: the lenses are a baseline apart in
        # a plume metres across, and the dose is the costly part.
        start = self.rig(world_after(world, -world.t_s))
        middle = 0.5 * (start.left.T_world_cam[:3, 3] + start.right.T_world_cam[:3, 3])
        middle = middle + combine_velocity_world_mps(world) * world.t_s
        count = lens_dirt_count(plume.spec.lens_dirt_per_dose, camera_dust_dose(world, middle))
        lenses = []
        for i in range(2):
            base = None if dust is None else dust[i]
            held = self._dirt.get(i)
            if held is None or held[0] != world.seed or held[1].base is not base:
                seed = lens_dirt_seed(world.seed, self.spec.name, i)
                held = (world.seed, GatheringLens(base, self.spec.imaging.dust, self.shape, seed))
                self._dirt[i] = held
            lenses.append(held[1].at(count))
        return (lenses[0], lenses[1])

    def lens_state(self) -> object:
        """What lasts on the lenses between frames (the dust, the raindrops and their
        time), to hand back to :meth:`restore_lens_state` when a captured frame is
        discarded: the next capture then draws as if that frame had never been taken."""
        return (self._dust, self._rain, self._rain_t_s)

    def restore_lens_state(self, state: object) -> None:
        """Put back a :meth:`lens_state`."""
        self._dust, self._rain, self._rain_t_s = state  # type: ignore[misc]

    def rig(self, world: WorldState) -> StereoCamera:
        """The rectified rig at its pose in ``world`` (the one :meth:`capture` uses)."""
        return StereoCamera.from_spec(self.spec, world)

    def capture(
        self,
        world: WorldState,
        rng: np.random.Generator,
        truth: Collection[str] = (),
        window: tuple[slice, slice] | None = None,
    ) -> StereoCapture:
        """Render and form both views of ``world``; ``truth`` names any of
        :data:`TRUTH_LAYERS` to add. Only what is asked for is rendered: without truth each
        view is one colour pass.

        ``window``: (rows, columns) slices of the pixels the caller reads in both views
        (a perception that looks at part of the image); None = all. Each view then forms
        only those pixels and renders only what they depend on
        (:func:`sensors.imaging.radiance_needed`: the window and the auto-exposure
        meter's region, or the whole image), and every pixel formed has the value it has
        in a capture of the whole image with the same ``rng`` state
        (``StereoCapture.windows`` says which were formed). Truth layers cover the pixels
        rendered.

        Motion blur (``spec.imaging.motion_blur``, :mod:`sensors.motion_blur`): with a
        method other than ``off`` the radiance each view forms its image from is the
        scene integrated over that view's exposure time e, centred on ``world.t_s``. The
        time is ``exposure_s`` for a fixed exposure, and for auto exposure the time the
        meter picks on the view's un-blurred render at ``world.t_s`` (through the lens, as
        :func:`sensors.imaging.form_image` meters; a render that also draws depth, as
        ``velocity`` and truth do, differs from a colour-only one in the few pixels where
        two surfaces lie within one depth-buffer step); the image is then formed at that
        time. ``subframes`` renders the pair at ``world_after(world, δ)`` for the offsets δ of
        :func:`sensors.motion_blur.subframe_offsets` and averages the radiance (views of
        different exposure times are rendered in calls of their own, the other view
        limited to one pixel, so each sub-frame keeps the pair's shadow map); with auto
        exposure or truth it renders the instant ``world.t_s`` once more. ``velocity``
        renders once, with depth and labels, and blurs each view along its pixels' image
        motion between the cameras and bodies of ``world_after(world, ∓e/2)``. Both render
        the whole image (a ``window`` limits only the pixels formed, and the truth layers
        then cover every pixel). The truth layers (depth, labels, disparity) are those of
        the instant ``world.t_s``. With ``off`` the capture is the still instant, byte for
        byte."""
        unknown = set(truth) - set(TRUTH_LAYERS)
        if unknown:
            raise ValueError(
                f"truth: unknown layer(s) {sorted(unknown)}; allowed: {', '.join(TRUTH_LAYERS)}"
            )
        if window is not None:
            window = image_window(window, self.shape)
        rig = self.rig(world)
        cameras = (rig.left, rig.right)
        if self._scene is None:
            self._scene = build_scene(world, list(cameras), base_dir=self._base_dir)
        else:
            update_scene(self._scene, world)
        want_depth = "depth" in truth or "disparity" in truth
        own_dust, rain = self._lens(world.t_s, rng)
        dust = self._with_dirt(world, rig, own_dust)
        lights = light_rig(world)  # one rig for both views and the sun on both lenses
        images, exposures, depths = [], [], []
        labels = None
        outputs = []
        for i in range(len(cameras)):
            view_outputs = ["rgb"]
            if want_depth:
                view_outputs.append("depth")
            if i == 0 and "labels" in truth:
                view_outputs.append("labels")
            outputs.append(view_outputs)
        rois = []
        for cam in cameras:
            roi = None
            if self.spec.imaging.exposure.roi == "cart":
                roi = cart_roi_mask(world, cam)
                if roi is None or not roi.any():
                    roi = np.ones(self.shape, dtype=bool)
            rois.append(roi)
        if self.spec.imaging.motion_blur.method != "off":
            return self._capture_blurred(world, rng, truth, window, rig, lights, rois, dust)
        raining = rain is not None
        drawn = [radiance_needed(self.spec.imaging, self.shape, window, r, raining) for r in rois]
        # Both views in one call: one shadow map for the pair, the right view drawn while
        # the left is rasterised. The readback buffers are read at once (copy=False).
        renders = self._raster.render_views(
            world,
            cameras,
            outputs,
            scene=self._scene,
            lights=lights,
            copy=False,
            windows=drawn,
        )
        windows = []
        for i, (cam, rendered) in enumerate(zip(cameras, renders, strict=True)):
            formed = form_image(
                rendered["rgb"],
                self.spec.imaging,
                rng,
                roi_mask=rois[i],
                sun_radiance_in_view=sun_on_lens(lights, cam.T_world_cam),
                dust=None if dust is None else dust[i],
                rain=None if rain is None else rain[i],
                window=window,
            )
            windows.append(formed.window)
            images.append(formed.image)
            exposures.append(formed.exposure_s)
            if want_depth:
                depths.append(copy_window(rendered["depth"], "depth", drawn[i]))
            if "labels" in rendered:
                labels = copy_window(rendered["labels"], "labels", drawn[i])
        disparity = None
        if "disparity" in truth:
            d, occluded = disparity_from_depth(depths[0], depths[1], rig)
            disparity = np.where(occluded, np.float32(np.nan), d).astype(np.float32)
        return StereoCapture(
            rig=rig,
            left=images[0],
            right=images[1],
            exposure_s=(exposures[0], exposures[1]),
            depth_left_m=depths[0] if want_depth else None,
            depth_right_m=depths[1] if want_depth else None,
            labels_left=labels,
            disparity_px=disparity,
            windows=(windows[0], windows[1]),
        )

    def _capture_blurred(
        self,
        world: WorldState,
        rng: np.random.Generator,
        truth: Collection[str],
        window: tuple[slice, slice] | None,
        rig: StereoCamera,
        lights: LightRig,
        rois: list[np.ndarray | None],
        dust: tuple[LensDust | None, LensDust | None] | None,
    ) -> StereoCapture:
        """:meth:`capture` with motion blur on (its docstring); the lens state is drawn
        and ``dust`` is the lenses' dust with their dirt."""
        imaging = self.spec.imaging
        blur = imaging.motion_blur
        if blur.method not in BLUR_METHODS:
            raise ValueError(
                f"camera {self.spec.name!r}: imaging.motion_blur.method must be 'off' or one "
                f"of {', '.join(map(repr, BLUR_METHODS))}, got {blur.method!r}"
            )
        if imaging.exposure.mode not in ("fixed", "auto"):
            raise ValueError(
                f"camera {self.spec.name!r}: imaging.exposure.mode must be 'fixed' or "
                f"'auto', got {imaging.exposure.mode!r}"
            )
        assert self._scene is not None  # built by capture
        rain = self._rain
        cameras = (rig.left, rig.right)
        suns = [sun_on_lens(lights, cam.T_world_cam) for cam in cameras]
        velocity = blur.method == "velocity"
        auto = imaging.exposure.mode == "auto"
        want_depth = "depth" in truth or "disparity" in truth
        # The render of the instant itself: what the velocity method blurs, what the meter
        # reads, and the truth layers.
        outputs: list[list[str]] = []
        for i in range(len(cameras)):
            view_outputs = ["rgb"] if velocity or auto else []
            if velocity or want_depth:
                view_outputs.append("depth")
            if velocity or (i == 0 and "labels" in truth):
                view_outputs.append("labels")
            outputs.append(view_outputs)
        raining = rain is not None
        # What each view's meter and image read of the instant's render (None = all).
        metered = [radiance_needed(imaging, self.shape, window, r, raining) for r in rois]
        # The velocity method renders that, grown by VELOCITY_WINDOW_MARGIN_PX, when no
        # truth layer wants the whole image; a blur that reads past it is redone whole.
        # Its colour, depth and labels are then drawn in one lit pass (the colour is the
        # still render's, bit for bit).
        drawn: list[tuple[slice, slice] | None] = [None, None]
        lean = velocity and not want_depth and "labels" not in truth
        if lean:
            drawn = [_grown(m, VELOCITY_WINDOW_MARGIN_PX, self.shape) for m in metered]

        def render_centre(windows: list[tuple[slice, slice] | None]) -> list[dict[str, np.ndarray]]:
            return self._raster.render_views(
                world,
                cameras,
                [o if o else ["depth"] for o in outputs],
                scene=self._scene,
                lights=lights,
                copy=False,
                windows=[w if o else _ONE_PIXEL for w, o in zip(windows, outputs, strict=True)],
                one_pass=lean,
            )

        centre: list[dict[str, np.ndarray]] = []
        if any(outputs):
            centre = render_centre(drawn)
        depths = [copy_window(c["depth"], "depth", None) for c in centre] if want_depth else []
        labels = None
        if "labels" in truth:
            labels = copy_window(centre[0]["labels"], "labels", None)
        exposures = [
            self._metered(centre[i]["rgb"], i, rois[i], suns[i], dust, metered[i])
            if auto
            else float(imaging.exposure.exposure_s)
            for i in range(len(cameras))
        ]
        # Each view is formed at its exposure time, fixed.
        formed_specs = [
            dataclasses.replace(
                imaging,
                exposure=dataclasses.replace(imaging.exposure, mode="fixed", exposure_s=e),
            )
            for e in exposures
        ]
        if velocity:
            # Only the pixels each view forms are blurred (each has the value it has in
            # the whole image's blur).
            regions = [
                radiance_needed(formed_specs[i], self.shape, window, rois[i], raining)
                for i in range(len(cameras))
            ]
            blurred = [
                self._velocity(world, i, cameras[i], centre[i], exposures[i], regions[i])
                for i in range(len(cameras))
            ]
            if any(
                d is not None and not _within(read, d)
                for (_, read), d in zip(blurred, drawn, strict=True)
            ):
                self.velocity_rerenders += 1
                centre = render_centre([None, None])
                blurred = [
                    self._velocity(world, i, cameras[i], centre[i], exposures[i], regions[i])
                    for i in range(len(cameras))
                ]
            radiance = [b[0] for b in blurred]
        else:
            radiance = self._subframes(world, exposures)
        images, windows = [], []
        for i in range(len(cameras)):
            formed = form_image(
                radiance[i],
                formed_specs[i],
                rng,
                roi_mask=rois[i],
                sun_radiance_in_view=suns[i],
                dust=None if dust is None else dust[i],
                rain=None if rain is None else rain[i],
                window=window,
            )
            images.append(formed.image)
            windows.append(formed.window)
        disparity = None
        if "disparity" in truth:
            d, occluded = disparity_from_depth(depths[0], depths[1], rig)
            disparity = np.where(occluded, np.float32(np.nan), d).astype(np.float32)
        return StereoCapture(
            rig=rig,
            left=images[0],
            right=images[1],
            exposure_s=(exposures[0], exposures[1]),
            depth_left_m=depths[0] if want_depth else None,
            depth_right_m=depths[1] if want_depth else None,
            labels_left=labels,
            disparity_px=disparity,
            windows=(windows[0], windows[1]),
        )

    def _metered(
        self,
        rgb: np.ndarray,
        view: int,
        roi: np.ndarray | None,
        sun: np.ndarray,
        dust: tuple[LensDust | None, LensDust | None] | None,
        read: tuple[slice, slice] | None,
    ) -> float:
        """The auto exposure of ``view`` metered on its render ``rgb`` through its lens
        (raindrops, then ``dust``: its own and the dirt it gathered), as
        :func:`sensors.imaging.form_image` meters: on the pixels ``read``
        (:func:`sensors.imaging.radiance_needed`, None = all)."""
        imaging = self.spec.imaging
        scene = check_radiance(rgb if read is None else rgb[read])
        if self._rain is not None:
            scene = self._rain[view].apply(scene)
        lens = None if dust is None else dust[view]
        if lens is not None:
            scene = lens.apply(scene, sun, read)
        if roi is not None and read is not None:
            roi = roi[read]
        return exposure_time(scene, imaging.exposure, imaging.noise, roi)

    def _velocity(
        self,
        world: WorldState,
        view: int,
        camera: PinholeCamera,
        rendered: dict[str, np.ndarray],
        exposure_s: float,
        region: tuple[slice, slice] | None,
    ) -> tuple[np.ndarray, tuple[slice, slice]]:
        """The ``velocity`` blur of ``view`` (``camera`` in ``world``, its render
        ``rendered``) over ``exposure_s``, of the pixels of ``region`` (None = all; the
        others are 0), and the pixels of the render it read
        (:func:`sensors.motion_blur.velocity_blur_reading`)."""
        ends = []
        for dt_s in (-0.5 * exposure_s, 0.5 * exposure_s):
            moved = world_after(world, dt_s)
            rig = self.rig(moved)
            ends.append(MotionFrame.of((rig.left, rig.right)[view], moved))
        return velocity_blur_reading(
            rendered["rgb"],
            rendered["depth"],
            rendered["labels"],
            MotionFrame.of(camera, world),
            ends[0],
            ends[1],
            self.spec.imaging.motion_blur.taps,
            region,
        )

    def _subframes(self, world: WorldState, exposures: list[float]) -> list[np.ndarray]:
        """The ``subframes`` blur of both views of ``world``: per view the mean radiance
        of the renders at its sub-frame offsets (views of one exposure time share every
        render)."""
        assert self._scene is not None  # built by capture
        count = self.spec.imaging.motion_blur.subframes
        views = range(len(exposures))
        groups = [(exposures[0], tuple(views))]
        if any(e != exposures[0] for e in exposures):
            groups = [(exposures[i], (i,)) for i in views]
        means = [RadianceMean() for _ in views]
        for exposure_s, members in groups:
            for offset in subframe_offsets(exposure_s, count):
                moved = world_after(world, float(offset))
                update_scene(self._scene, moved)
                rig = self.rig(moved)
                renders = self._raster.render_views(
                    moved,
                    (rig.left, rig.right),
                    [["rgb"] for _ in views],
                    scene=self._scene,
                    lights=light_rig(moved),
                    copy=False,
                    windows=[None if i in members else _ONE_PIXEL for i in views],
                )
                for i in members:
                    means[i].add(renders[i]["rgb"])
        return [m.mean() for m in means]


def sized(spec: CameraSpec, width_px: int, height_px: int) -> CameraSpec:
    """``spec`` at another resolution (same field of view)."""
    for name, value in (("width_px", width_px), ("height_px", height_px)):
        if not (isinstance(value, int) and 8 <= value <= 8192):
            raise ValueError(f"{name} must be an integer in [8, 8192] px, got {value!r}")
    return dataclasses.replace(spec, width_px=width_px, height_px=height_px)


def frame_rng(seed: int, frame: int) -> np.random.Generator:
    """The random stream of frame ``frame`` of a run seeded ``seed``: independent of how
    frames are split between workers."""
    if not (isinstance(seed, int) and seed >= 0 and isinstance(frame, int) and frame >= 0):
        raise ValueError(f"seed and frame must be integers >= 0, got {seed!r}, {frame!r}")
    return np.random.default_rng(np.random.SeedSequence([seed, frame]))


__all__ = [
    "BLUR_METHODS",
    "TRUTH_LAYERS",
    "StereoCapture",
    "StereoCapturer",
    "cart_roi_mask",
    "frame_rng",
    "sized",
    "sun_on_lens",
]
