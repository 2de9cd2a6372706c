"""Spinning LiDARs: beam patterns, presets, and scans by depth images or exact raycasting.

A :class:`LidarSpec` is a beam pattern (channel elevations × azimuth columns) with range
limits, range noise and dropout; :data:`LIDAR_PRESETS` holds the vendors' patterns. A
:class:`Lidar` is a spec on a mount; :meth:`Lidar.scan` returns one revolution as a
:class:`PointCloud`, by one of two interchangeable methods:

``"depth_images"`` — the seed's four steps (section 3.3.3):

1. Depth images from virtual pinhole cameras at the LiDAR's origin (the fewest with
   sectors of at most 90°: 4 for 360°), rendered by a :class:`render.depth.DepthRenderer`
   (depth and labels only; :class:`render.raster.Rasterizer` as in the seed, or
   :class:`render.raycast.Raycaster` for exact depth images). With ``encoding="8bit"``
   each depth goes through the seed's colour packing (Eq. 3.20-3.21, the renderer's
   inverse gamma simulated); ``"float"`` skips it.
2. Decoding (Eq. 3.22) and back-projection (Eq. 3.23-3.24): a pixel (u, v) with depth Z
   is the point Z·((u − cx)/f, (v − cy)/f, 1) in the camera frame.
3. Resampling at the LiDAR's angles (Eq. 3.25-3.26): a beam with unit direction
   (x, y, z) in a camera's frame lands on image point (f·x/z + cx, f·y/z + cy), and its
   range is Z/z; ``sampling="nearest"`` (the seed's: the nearest pixel's point) or
   ``"bilinear"`` (inverse depth, exact on planes).
4. Gaussian range noise along each ray (shared with ``"raycast"``, below).

Steps 1-3 live in :mod:`sensors.depth_codec` (its docstring has the details,
:class:`~sensors.depth_codec.DepthImageOptions` the knobs).

``"raycast"`` — the same beams cast exactly by a :class:`render.depth.RayCastingRenderer`
(:class:`render.raycast.Raycaster`, all rays at once); the reference the benchmark holds
``"depth_images"`` to.

Choosing the method. :meth:`Lidar.scan` takes the renderer as an object, and the
renderer chooses: ``renderer=`` a ray-casting renderer (a Raycaster) scans by
``"raycast"``, any other depth renderer (a Rasterizer) by ``"depth_images"``. A
``method`` name given as well overrides the choice: ``"depth_images"`` with a Raycaster
renders the depth images by raycasting, and ``"raycast"`` with a renderer that cannot
cast rays is refused. Without ``renderer=`` the method is named (default ``"raycast"``)
and the renderer is ``raycaster=`` for ``"raycast"`` and ``rasterizer=`` for
``"depth_images"`` (the other is ignored, so a caller that picks the method by name may
pass both), else one the LiDAR makes on first use (a Raycaster, a Rasterizer) and
keeps. The same renderer class gives the same scan either way.

Frames. The LiDAR frame is x forward, y left, z up, origin at the optical centre;
azimuth is measured from +x toward +y, elevation from the xy-plane, positive up. Beams
all start at the origin (the Ouster's 27.67 mm beam-origin offset is not modelled).
:func:`sensors.mounts.mount_pose` gives a mount's pose in the camera optical frame (x
right, y down, z forward); the LiDAR frame is taken with +x along that optical axis, +y
along −x_optical and +z along −y_optical (:data:`R_OPTICAL_LIDAR`), so an unrotated mount
on a vehicle has the LiDAR's axes along the vehicle's.

Point order: ring-major, point ``i = ring · columns + column`` (a (channels, columns)
range image, Ouster's destaggered layout). Ring r is ``spec.elevation_deg[r]``; the
presets list channels top to bottom, as Ouster numbers them (Velodyne's ROS driver
numbers VLP-16 rings bottom to top). Column k has azimuth −hfov/2 + (k + ½)·hfov/N.

Noise (step 4, both methods): a beam whose true range is within [min_range_m,
max_range_m] returns, unless dropped (probability ``dropout``); its range gets
n ~ N(μ, σ(d)²), σ(d) = a + b·d, added along its ray (seed: n ~ N(μ, σ²) along
(X, Y, Z)). A draw with rng takes ``rng.random(n)`` then ``rng.standard_normal(n)`` for
all n beams, whatever they hit, so the same rng state gives the same cloud.

The module is longer than the project's ~600 lines because the beam pattern, the presets,
the two scan methods and the noise all read one :class:`LidarSpec` and are tested as one
scan; each method's steps are helpers of :class:`Lidar`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from render.depth import DEPTH_OUTPUTS, DepthRenderer, RayCastingRenderer
from render.geometry import Label
from scenes.suggest import did_you_mean
from sensors.camera import PinholeCamera
from sensors.depth_codec import DepthImageOptions, DepthView, depth_views, sample_view
from sensors.mounts import mount_pose

if TYPE_CHECKING:
    from render.geometry import SceneGeometry
    from render.raster import Rasterizer
    from render.raycast import Raycaster
    from scenes.world import LidarMountSpec, MountSpec, WorldState

#: The LiDAR frame's axes in the camera optical frame (columns: LiDAR x, y, z).
R_OPTICAL_LIDAR = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

#: Label of a beam with no return.
NO_RETURN_LABEL = int(Label.SKY)

Method = Literal["depth_images", "raycast"]
METHODS: tuple[str, ...] = ("depth_images", "raycast")


# -- the beam pattern ------------------------------------------------------------------------


@dataclass(frozen=True)
class LidarSpec:
    """A spinning LiDAR's beam pattern, range limits and errors.

    Attributes
    ----------
    name:
        Free text.
    elevation_deg:
        Channel elevations, deg from the LiDAR's xy-plane, positive up; ring r is entry r.
    azimuth_samples:
        Columns per revolution (over ``hfov_deg``).
    hfov_deg:
        Horizontal field of view, deg, centred on +x; 360 for a full revolution.
    rate_hz:
        Revolutions per second (for :attr:`points_per_second`; a scan is one revolution
        of a static world).
    min_range_m, max_range_m:
        Returns are kept for true ranges in [min, max], m.
    range_noise_m, range_noise_per_m:
        Range noise σ(d) = a + b·d: a in m, b in m per m of range.
    range_bias_m:
        Mean μ of the range noise, m (seed: n ~ N(μ, σ²)).
    dropout:
        Probability in [0, 1) that a beam which would return does not.
    """

    name: str
    elevation_deg: tuple[float, ...]
    azimuth_samples: int
    hfov_deg: float = 360.0
    rate_hz: float = 10.0
    min_range_m: float = 0.5
    max_range_m: float = 100.0
    range_noise_m: float = 0.0
    range_noise_per_m: float = 0.0
    range_bias_m: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        elev = tuple(float(e) for e in self.elevation_deg)
        if not elev or not all(math.isfinite(e) and -90.0 < e < 90.0 for e in elev):
            raise ValueError(
                f"elevation_deg must be a non-empty sequence of angles in (-90, 90) deg, got "
                f"{self.elevation_deg!r}"
            )
        object.__setattr__(self, "elevation_deg", elev)
        if int(self.azimuth_samples) != self.azimuth_samples or self.azimuth_samples < 1:
            raise ValueError(
                f"azimuth_samples must be a whole number >= 1, got {self.azimuth_samples!r}"
            )
        object.__setattr__(self, "azimuth_samples", int(self.azimuth_samples))
        if len(elev) * self.azimuth_samples > 2**26:
            raise ValueError(
                f"elevation_deg × azimuth_samples must be at most 2**26 beams, got "
                f"{len(elev)} × {self.azimuth_samples}"
            )
        _check(self.hfov_deg, "hfov_deg", 0.0, 360.0, lo_open=True)
        _check(self.rate_hz, "rate_hz", 0.0, 1e4, lo_open=True)
        _check(self.min_range_m, "min_range_m", 0.0, 1e5)
        _check(self.max_range_m, "max_range_m", 0.0, 1e6, lo_open=True)
        if not self.max_range_m > self.min_range_m:
            raise ValueError(
                f"max_range_m must exceed min_range_m={self.min_range_m!r}, got "
                f"{self.max_range_m!r}"
            )
        _check(self.range_noise_m, "range_noise_m", 0.0, 100.0)
        _check(self.range_noise_per_m, "range_noise_per_m", 0.0, 1.0)
        _check(self.range_bias_m, "range_bias_m", -100.0, 100.0)
        _check(self.dropout, "dropout", 0.0, 1.0, hi_open=True)

    @property
    def channels(self) -> int:
        """Number of channels (rings)."""
        return len(self.elevation_deg)

    @property
    def points_per_revolution(self) -> int:
        return self.channels * self.azimuth_samples

    @property
    def points_per_second(self) -> float:
        return self.points_per_revolution * self.rate_hz

    @property
    def has_errors(self) -> bool:
        """True when scans draw noise or dropout (and so need an rng)."""
        return (
            self.range_noise_m > 0
            or self.range_noise_per_m > 0
            or self.range_bias_m != 0
            or self.dropout > 0
        )

    def elevation_rad(self) -> np.ndarray:
        """(channels,) float64 ring elevations, rad."""
        return np.radians(np.asarray(self.elevation_deg, dtype=np.float64))

    def azimuth_rad(self) -> np.ndarray:
        """(azimuth_samples,) float64 column azimuths, rad, increasing from −hfov/2."""
        step = math.radians(self.hfov_deg) / self.azimuth_samples
        k = np.arange(self.azimuth_samples, dtype=np.float64)
        return -0.5 * math.radians(self.hfov_deg) + (k + 0.5) * step

    def directions(self) -> np.ndarray:
        """(channels, azimuth_samples, 3) float64 unit beam directions, LiDAR frame."""
        el = self.elevation_rad()[:, None]
        az = self.azimuth_rad()[None, :]
        return np.stack(
            np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)),
            axis=-1,
        )

    def sigma_m(self, range_m: np.ndarray) -> np.ndarray:
        """Range noise σ(d) = a + b·d, m, for ranges ``range_m`` (any shape, m)."""
        return self.range_noise_m + self.range_noise_per_m * np.asarray(range_m, dtype=np.float64)

    def with_range_noise(self, sigma_m: float, per_m: float = 0.0) -> LidarSpec:
        """The same pattern with σ(d) = ``sigma_m`` + ``per_m``·d."""
        return replace(self, range_noise_m=float(sigma_m), range_noise_per_m=float(per_m))


def _check(
    value: float, name: str, lo: float, hi: float, lo_open: bool = False, hi_open: bool = False
) -> None:
    ok = isinstance(value, int | float | np.floating | np.integer) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        raise ValueError(f"{name} must be in {left}{lo:g}, {hi:g}{right}, got {value!r}")


def uniform_elevations(top_deg: float, bottom_deg: float, channels: int) -> tuple[float, ...]:
    """``channels`` elevations evenly spaced from ``top_deg`` down to ``bottom_deg``."""
    return tuple(float(e) for e in np.linspace(top_deg, bottom_deg, channels))


#: Ouster OS0 (Rev 6/7 datasheets): 90° vertical field of view, "uniform" beam spacing
#: (about +45° to −46° in the calibration files of real OS0-32 and OS0-128 "uniform" units;
#: taken as ±45°), 512, 1024 or 2048 columns at 10 Hz. Minimum and maximum range of the
#: OS0 were not found: chosen 0.5 m and 50 m (a short-range unit; the OS1 datasheet gives
#: 0.8-120 m). Precision: the seed gives ±1.5-5 cm for its OS0-64 and Ouster states
#: repeatability as 1 σ (OS1 datasheet: ±1.5 cm at high SNR, ±3 cm at SNR 100); chosen
#: σ(d) = 1.5 cm + 0.002·d, the slope O3DE uses for the OS0-64, which reaches 5 cm at
#: 17.5 m.
_OS0 = {
    "hfov_deg": 360.0,
    "rate_hz": 10.0,
    "min_range_m": 0.5,
    "max_range_m": 50.0,
    "range_noise_m": 0.015,
    "range_noise_per_m": 0.002,
}

#: Velodyne VLP-16 (user manual, Table 9-1 and section 8.3.1; datasheet): 16 lasers from
#: −15° to +15° every 2°, 0.2° azimuth steps at 10 Hz (1800 columns), range up to 100 m,
#: "±3 cm typical" accuracy, taken as σ = 3 cm (HELIOS++ models the VLP-16 so). Minimum
#: range not in the datasheet: chosen 0.5 m. The lasers' vertical offsets (≤ 11.2 mm) are
#: not modelled.
LIDAR_PRESETS: Mapping[str, LidarSpec] = MappingProxyType(
    {
        "ouster_os0_64": LidarSpec(
            "Ouster OS0-64", uniform_elevations(45.0, -45.0, 64), 1024, **_OS0
        ),
        "ouster_os0_128": LidarSpec(
            "Ouster OS0-128", uniform_elevations(45.0, -45.0, 128), 1024, **_OS0
        ),
        "velodyne_vlp16": LidarSpec(
            "Velodyne VLP-16",
            uniform_elevations(15.0, -15.0, 16),
            1800,
            hfov_deg=360.0,
            rate_hz=10.0,
            min_range_m=0.5,
            max_range_m=100.0,
            range_noise_m=0.03,
        ),
    }
)


def lidar_preset(name: str) -> LidarSpec:
    """The preset called ``name`` (a key of :data:`LIDAR_PRESETS`)."""
    try:
        return LIDAR_PRESETS[name]
    except KeyError:
        raise ValueError(
            f"preset must be one of {', '.join(LIDAR_PRESETS)}, got {name!r}"
        ) from None


def _choose_renderer(
    method: Method | None,
    renderer: DepthRenderer | None,
    rasterizer: Rasterizer | None,
    raycaster: Raycaster | None,
) -> tuple[Method, DepthRenderer | None]:
    """The method of a :meth:`Lidar.scan` and the renderer given for it (None: the
    LiDAR's own), from its arguments (module docstring, "Choosing the method")."""
    if method is not None and method not in METHODS:
        raise ValueError(
            f"method must be one of {', '.join(METHODS)}, got {method!r}"
            f"{did_you_mean(method, METHODS)}"
        )
    if renderer is None:
        named: Method = "raycast" if method is None else method
        return named, raycaster if named == "raycast" else rasterizer
    if rasterizer is not None or raycaster is not None:
        raise ValueError(
            "give the renderer as renderer= or as rasterizer=/raycaster=, not both; got "
            f"renderer={type(renderer).__name__} and "
            f"{'rasterizer' if rasterizer is not None else 'raycaster'}="
        )
    if not isinstance(renderer, DepthRenderer):
        raise TypeError(
            "renderer must be a render.depth.DepthRenderer (render.raster.Rasterizer or "
            f"render.raycast.Raycaster), got {type(renderer).__name__}"
        )
    casts = isinstance(renderer, RayCastingRenderer)
    if method is None:
        return ("raycast" if casts else "depth_images"), renderer
    if method == "raycast" and not casts:
        raise ValueError(
            "method='raycast' needs a renderer that casts rays (a "
            "render.depth.RayCastingRenderer such as render.raycast.Raycaster), got "
            f"{type(renderer).__name__}"
        )
    return method, renderer


# -- the point cloud ------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PointCloud:
    """One revolution: every beam of the pattern, in ring-major order (module docstring).

    Attributes
    ----------
    xyz:
        (n, 3) float32 points, LiDAR frame, m; NaN where not ``valid``.
    range_m:
        (n,) float32 distance from the origin, m; NaN where not ``valid``.
    azimuth_rad, elevation_rad:
        (n,) float32 the beam's nominal angles, rad (the points of ``"depth_images"`` with
        nearest sampling deviate from them by up to half a pixel).
    ring:
        (n,) uint16 channel index into ``spec.elevation_deg``.
    label:
        (n,) uint8 :class:`render.geometry.Label` of the surface hit; ``SKY`` (0) where
        not ``valid``.
    valid:
        (n,) bool, True for a return.
    shape:
        (channels, columns): ``field.reshape(shape)`` is a range image.
    """

    xyz: np.ndarray
    range_m: np.ndarray
    azimuth_rad: np.ndarray
    elevation_rad: np.ndarray
    ring: np.ndarray
    label: np.ndarray
    valid: np.ndarray
    shape: tuple[int, int]

    def __len__(self) -> int:
        return len(self.range_m)

    def to_world(self, T_world_sensor: np.ndarray) -> np.ndarray:
        """(n, 3) float64 points in the world frame, m (NaN where not ``valid``), for the
        LiDAR pose ``T_world_sensor`` (4, 4) (LiDAR frame → world, :meth:`Lidar.pose`)."""
        T = np.asarray(T_world_sensor, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_world_sensor must be a finite (4, 4) pose, got shape {T.shape}")
        return self.xyz.astype(np.float64) @ T[:3, :3].T + T[:3, 3]


# -- the sensor -----------------------------------------------------------------------------


class Lidar:
    """A :class:`LidarSpec` on a mount.

    Parameters
    ----------
    spec:
        The beam pattern and its errors.
    mount:
        A :class:`scenes.world.MountSpec` (posed each scan by
        :func:`sensors.mounts.mount_pose`, then turned into the LiDAR frame with
        :data:`R_OPTICAL_LIDAR`), or a fixed (4, 4) ``T_world_lidar`` (LiDAR frame → world).
    depth_options:
        Default :class:`DepthImageOptions` of ``"depth_images"`` scans.

    A scan given no renderer uses the LiDAR's own, created on first use and kept (a
    Raycaster for ``"raycast"``, a Rasterizer for ``"depth_images"``); pass one to
    :meth:`scan` to share it. The virtual cameras of each :class:`DepthImageOptions` are
    kept too.
    """

    def __init__(
        self,
        spec: LidarSpec,
        mount: MountSpec | np.ndarray,
        depth_options: DepthImageOptions | None = None,
    ) -> None:
        if not isinstance(spec, LidarSpec):
            raise TypeError(f"spec must be a LidarSpec, got {type(spec).__name__}")
        self.spec = spec
        if isinstance(mount, np.ndarray | list | tuple):
            T = np.asarray(mount, dtype=np.float64)
            R = T[:3, :3] if T.shape == (4, 4) else np.zeros((3, 3))
            if (
                T.shape != (4, 4)
                or not np.all(np.isfinite(T))
                or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
                or np.linalg.det(R) < 0
            ):
                raise ValueError(
                    f"mount must be a MountSpec or a finite rigid (4, 4) T_world_lidar, got an "
                    f"array of shape {T.shape}"
                )
            self._fixed_pose: np.ndarray | None = T.copy()
            self.mount: MountSpec | None = None
        else:
            self._fixed_pose = None
            self.mount = mount
        self.depth_options = DepthImageOptions() if depth_options is None else depth_options
        self._directions = spec.directions().reshape(-1, 3)
        self._views: dict[DepthImageOptions, list[DepthView]] = {}
        self._rasterizer: Rasterizer | None = None
        self._raycaster: Raycaster | None = None

    @classmethod
    def from_mount_spec(cls, lidar: LidarMountSpec, **kwargs: Any) -> Lidar:
        """The LiDAR a scenario's ``lidars:`` entry describes: its preset at its mount, with
        ``range_noise_m`` >= 0 replacing the preset's noise by that constant σ."""
        spec = lidar_preset(lidar.preset)
        if lidar.range_noise_m >= 0:
            spec = spec.with_range_noise(lidar.range_noise_m)
        return cls(spec, lidar.mount, **kwargs)

    def pose(self, world: WorldState | None) -> np.ndarray:
        """(4, 4) float64 ``T_world_lidar`` (LiDAR frame → world) in ``world``."""
        if self.mount is None:
            assert self._fixed_pose is not None  # one of the two is set in __init__
            return self._fixed_pose.copy()
        if world is None:
            raise ValueError("world is needed to pose a LiDAR on a MountSpec, got None")
        T = np.asarray(mount_pose(self.mount, world), dtype=np.float64).copy()
        T[:3, :3] = T[:3, :3] @ R_OPTICAL_LIDAR
        return T

    def virtual_cameras(
        self, world: WorldState | None, options: DepthImageOptions | None = None
    ) -> list[PinholeCamera]:
        """The pinhole cameras ``"depth_images"`` renders, posed in ``world``."""
        T = self.pose(world)
        return [view.camera(T) for view in self._views_for(options)]

    def scan(
        self,
        world: WorldState | None,
        method: Method | None = None,
        *,
        renderer: DepthRenderer | None = None,
        rng: np.random.Generator | None = None,
        ideal: bool = False,
        scene: SceneGeometry | None = None,
        options: DepthImageOptions | None = None,
        rasterizer: Rasterizer | None = None,
        raycaster: Raycaster | None = None,
    ) -> PointCloud:
        """One revolution of the LiDAR in ``world``.

        Parameters
        ----------
        world:
            The :class:`scenes.WorldState`; None with a fixed pose and ``scene`` given.
        method:
            ``"depth_images"`` (the seed's four steps) or ``"raycast"`` (exact); None
            (default): the renderer's method, ``"raycast"`` without one (module
            docstring, "Choosing the method").
        renderer:
            The :class:`render.depth.DepthRenderer` to scan with: a
            :class:`render.depth.RayCastingRenderer` (``render.raycast.Raycaster``)
            casts the beams, any other (``render.raster.Rasterizer``) renders depth
            images. Not together with ``rasterizer``/``raycaster``.
        rng:
            Draws range noise and dropout; needed when the spec has either, unless
            ``ideal``.
        ideal:
            True for clean data: no noise, no dropout (range limits still apply).
        scene:
            The meshes; default ``render.meshes.build_scene(world)`` (nothing culled). Pass
            it to reuse one across scans (with ``render.meshes.update_scene``).
        options:
            Overrides ``depth_options`` for this scan.
        rasterizer, raycaster:
            Without ``renderer``: the renderer of ``"depth_images"`` and of ``"raycast"``
            scans instead of the LiDAR's own (the one the method does not use is
            ignored).

        Returns
        -------
        :class:`PointCloud` with ``spec.points_per_revolution`` points.

        Raises
        ------
        ValueError
            For an unknown ``method``, ``"raycast"`` with a renderer that does not cast
            rays, ``renderer`` given with ``rasterizer``/``raycaster``, a missing ``rng``
            or a missing ``scene``.
        TypeError
            When ``renderer`` is not a :class:`render.depth.DepthRenderer`.
        """
        method, given = _choose_renderer(method, renderer, rasterizer, raycaster)
        if not ideal and self.spec.has_errors and rng is None:
            raise ValueError(
                f"rng must be a numpy.random.Generator: spec {self.spec.name!r} has range "
                f"noise or dropout (or pass ideal=True for clean data), got None"
            )
        T = self.pose(world)
        if scene is None:
            if world is None:
                raise ValueError("scan needs a WorldState or a scene= (SceneGeometry), got neither")
            from render.meshes import build_scene

            scene = build_scene(world, None)
        chosen = self._own_renderer(method) if given is None else given
        if method == "raycast":
            assert isinstance(chosen, RayCastingRenderer)  # _choose_renderer pairs them
            range_m, rays, label = self._raycast(T, scene, chosen)
        else:
            range_m, rays, label = self._depth_images(T, scene, options, chosen)
        return self._measure(range_m, rays, label, None if ideal else rng)

    # -- internals ----------------------------------------------------------------------

    def _views_for(self, options: DepthImageOptions | None) -> list[DepthView]:
        options = self.depth_options if options is None else options
        views = self._views.get(options)
        if views is None:
            spec = self.spec
            azimuth = np.broadcast_to(spec.azimuth_rad(), (spec.channels, spec.azimuth_samples))
            views = depth_views(self._directions, azimuth.reshape(-1), spec.hfov_deg, options)
            self._views[options] = views
        return views

    def _own_renderer(self, method: Method) -> DepthRenderer:
        """The LiDAR's own renderer for ``method``, made on first use."""
        if method == "raycast":
            if self._raycaster is None:
                from render.raycast import Raycaster

                self._raycaster = Raycaster()
            return self._raycaster
        if self._rasterizer is None:
            from render.raster import Rasterizer

            self._rasterizer = Rasterizer()
        return self._rasterizer

    def _raycast(
        self, T: np.ndarray, scene: SceneGeometry, raycaster: RayCastingRenderer
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(self._directions)
        origins = np.broadcast_to(T[:3, 3], (n, 3))
        hits = raycaster.cast(origins, self._directions @ T[:3, :3].T, scene)
        range_m = np.where(hits.hit, hits.t.astype(np.float64), np.nan)
        return range_m, self._directions, hits.label

    def _depth_images(
        self,
        T: np.ndarray,
        scene: SceneGeometry,
        options: DepthImageOptions | None,
        renderer: DepthRenderer,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        options = self.depth_options if options is None else options
        n = len(self._directions)
        range_m = np.full(n, np.nan)
        label = np.full(n, NO_RETURN_LABEL, dtype=np.uint8)
        rays = self._directions.copy()
        for view in self._views_for(options):
            out = renderer.render(None, view.camera(T), DEPTH_OUTPUTS, scene=scene)
            label[view.beams] = out["labels"].reshape(-1)[view.nearest]
            range_m[view.beams], pixel_rays = sample_view(view, out["depth"], options)
            if pixel_rays is not None:
                rays[view.beams] = pixel_rays
        hit = np.isfinite(range_m) & (range_m > 0)
        label[~hit] = NO_RETURN_LABEL
        return np.where(hit, range_m, np.nan), rays, label

    def _measure(
        self,
        range_m: np.ndarray,
        rays: np.ndarray,
        label: np.ndarray,
        rng: np.random.Generator | None,
    ) -> PointCloud:
        """Range limits, dropout and noise (step 4), then the point cloud."""
        spec = self.spec
        n = len(range_m)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(range_m) & (range_m >= spec.min_range_m)
            valid &= range_m <= spec.max_range_m
        measured = range_m
        if rng is not None:
            keep = rng.random(n) >= spec.dropout
            noise = rng.standard_normal(n)
            with np.errstate(invalid="ignore"):
                measured = range_m + spec.range_bias_m + spec.sigma_m(range_m) * noise
                valid &= keep & (measured > 0)
        measured = np.where(valid, measured, np.nan)
        xyz = rays * measured[:, None]
        shape = (spec.channels, spec.azimuth_samples)
        az = np.broadcast_to(spec.azimuth_rad().astype(np.float32), shape).reshape(-1)
        el = np.broadcast_to(spec.elevation_rad().astype(np.float32)[:, None], shape).reshape(-1)
        ring = np.repeat(np.arange(spec.channels, dtype=np.uint16), spec.azimuth_samples)
        return PointCloud(
            xyz=xyz.astype(np.float32),
            range_m=measured.astype(np.float32),
            azimuth_rad=az.copy(),
            elevation_rad=el.copy(),
            ring=ring,
            label=np.where(valid, label, NO_RETURN_LABEL).astype(np.uint8),
            valid=valid,
            shape=shape,
        )
