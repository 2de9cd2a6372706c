"""Offscreen rasterizer: linear colour, metric depth and labels for pinhole cameras.

:class:`Rasterizer` draws a :class:`~render.geometry.SceneGeometry` through OpenGL 3.3
core on OSMesa (:mod:`render.gl_context`; no window, no pyrender) for any pinhole camera,
lit by a :class:`~render.lights.LightRig` (from the world's lighting by default). For
``"depth"`` and ``"labels"`` it is a :class:`render.depth.DepthRenderer`, interchangeable
with :class:`render.raycast.Raycaster`.

Formats
-------
One framebuffer object per image size and view of a :meth:`Rasterizer.render_views` call
(reused; the :data:`MAX_TARGETS` most recent are kept), read back into preallocated
arrays:

==============  =======================  ================================================
attachment      format                   content
==============  =======================  ================================================
colour 0        ``GL_RGB32F``            linear radiance (``"rgb"``), cleared to 0
colour 1        ``GL_R32F``              camera-frame z, m (``"depth"``), cleared to NaN
colour 2        ``GL_R8UI``              :class:`~render.geometry.Label`, cleared to SKY
depth           ``GL_DEPTH_COMPONENT24``  visibility only (never read back)
==============  =======================  ================================================

Depth is the camera-frame z of the surface, interpolated from the vertices (not
reconstructed from the depth buffer), so its precision is float32's. The near plane is
:data:`NEAR_M` (0.05 m: closer geometry is clipped); the far plane lies just beyond the
farthest corner of the scene's bounding box. The z-buffer resolves surfaces about
z²/(near · 2²⁴) apart (1 cm at 100 m).

Projection matches OpenCV at pixel centres: image point (u, v) (``u = fx·x/z + skew·y/z +
cx``, ``v = fy·y/z + cy``) maps to window coordinates (u + 0.5, v + 0.5), so a point that
``sensors.PinholeCamera.project`` puts at (u, v) lands in pixel (round(u), round(v)). The
projection flips y, so row 0 of every output is the top of the image without a copy.

Passes
------
1. Sun shadow map (only with ``"rgb"``, a sun above the horizon and ``rig.shadows``):
   orthographic along the sun, fitted each frame to the part of the scene's bounding box
   the camera sees (every camera of a :meth:`Rasterizer.render_views` call, which share
   the map) within :data:`SHADOW_DISTANCE_M` (the smallest square over rotations
   about the sun axis), ``GL_DEPTH_COMPONENT32F`` of :data:`SHADOW_MAP_PX`² texels (2.2 cm
   for the default IPM camera), hardware 2 × 2 bilinear PCF, slope-scaled bias
   (``glPolygonOffset`` in the pass and a receiver bias of 1 + 1.5·tan θ texels).
2. Depth and labels of every part with a shader that does nothing else (``GL_LESS``).
   Without ``"rgb"`` this is the whole frame: no lighting, no shadow pass.
3. Lit pass (with ``"rgb"``): each visible pixel is shaded once (``GL_EQUAL`` against the
   depth of pass 2), grouped by shader variant (:class:`render.shaders.LitFeatures`:
   texture, specular, sun, shadows, spot count, fog are compiled in or out, since
   llvmpipe pays for both sides of every branch). For colour alone passes 2 and 3 are one
   lit pass with ``GL_LESS``, parts sorted nearest first so the depth test drops most
   hidden fragments before shading: the same image but where two parts lie within one
   depth-buffer step (tests: a few pixels in 10⁴).
4. Sky (with ``"rgb"``): a full-screen triangle at the far plane, run only where no
   geometry was drawn.

Parts whose bounding box lies wholly beyond one clip plane of a view are not drawn in it.
A view may be limited to a window of its pixels (``windows`` of
:meth:`Rasterizer.render_views`): the scissor keeps the others from being drawn, parts
outside the window's frustum are not drawn, and every pixel inside it has the bytes of
the whole image (the shadow map is fitted to the whole views either way).

GPU buffers are cached per :class:`~render.geometry.MeshPart` (by identity and
``version``): only changed parts are uploaded again, and buffers of parts no longer in
the scene are freed. Rendering is deterministic: the same scene, camera and lights give
the same bytes, in any process and with any llvmpipe thread count.

The module is longer than the project's ~600 lines because :class:`Rasterizer` is one
owner of one OpenGL context: its programs, buffers, shadow map, scissor and readback share
that state; the shaders are in :mod:`render.shaders`, the lights in :mod:`render.lights`,
the context in :mod:`render.gl_context`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from render import shaders
from render.geometry import MATERIALS, CameraLike, MeshPart, SceneGeometry, image_window
from render.gl_context import (
    GLContext,
    MeshBufferCache,
    PartBuffers,
    Program,
    RenderTarget,
    ShadowMap,
    get_context,
)
from render.lights import (
    LightRig,
    ShadowFit,
    box_corners,
    fit_sun_shadow,
    light_rig,
    visible_region_points,
)

if TYPE_CHECKING:
    from render.depth import DepthRenderer
    from scenes.world import WorldState

#: Outputs :meth:`Rasterizer.render` can produce.
SUPPORTED_OUTPUTS: tuple[str, ...] = ("rgb", "depth", "labels")

#: Near clipping plane, m along the optical axis (chosen: a lens never sits closer to a
#: surface it should see; small so the z-buffer still resolves 1 cm at 100 m).
NEAR_M = 0.05

#: The far plane lies this factor beyond the farthest scene bounding-box corner.
FAR_MARGIN = 1.01

#: Shadow-map size, texels per side (chosen: with SHADOW_DISTANCE_M, 2.2 cm texels for the
#: default 130° IPM camera and 1.8 cm for its chase camera).
SHADOW_MAP_PX = 2048

#: Shadows are fitted to what the camera sees up to this distance from it, m (beyond it
#: surfaces outside the map read as lit).
SHADOW_DISTANCE_M = 40.0

#: Slope-scaled depth offset of the shadow pass (glPolygonOffset factor, units).
SHADOW_POLYGON_OFFSET = (1.5, 2.0)
#: Parts drawn in the images but not into the sun's shadow map (chosen: the rising dust's
#: particles stand for a diffuse cloud; the few-centimetre hard shadows each would cast
#: are no better a model of the cloud's dimming of the sunlight, which is left out, and
#: drawing them costs as much as the rest of the shadow pass).
SHADOWLESS_PARTS = ("plume",)

#: Framebuffers kept, one per image size and view slot (least recently used ones are
#: freed; chosen: a stereo pair and a LiDAR's images at two sizes).
MAX_TARGETS = 6

#: Shadow-map coordinates from light clip space: [-1, 1]³ → [0, 1]³.
_CLIP_TO_UNIT = np.array(
    [[0.5, 0, 0, 0.5], [0, 0.5, 0, 0.5], [0, 0, 0.5, 0.5], [0, 0, 0, 1.0]], dtype=np.float64
)


@dataclass(frozen=True)
class FrameInfo:
    """What the last :meth:`Rasterizer.render` did (for tests and benchmarks).

    ``program``: ``"lit"`` (depth/label pass, then lit shading) or ``"cheap"`` (the
    depth/label pass only). ``lit_variants``: lit shader variants used (one per set of
    material and light features, :class:`render.shaders.LitFeatures`).
    ``shadow_pass``/``sky_pass``: whether those passes ran. ``uploads``: parts whose
    buffers were (re)uploaded; ``freed``: parts whose buffers were freed. ``draws``:
    geometry draw calls of the depth/label pass. ``near_m``/``far_m``: clip planes.
    ``shadow_texel_m``: world size of a shadow texel (NaN without a shadow pass).
    """

    outputs: tuple[str, ...]
    program: str
    lit_variants: int
    shadow_pass: bool
    sky_pass: bool
    uploads: int
    freed: int
    draws: int
    near_m: float
    far_m: float
    shadow_texel_m: float


@dataclass(frozen=True)
class _View:
    """One view of a frame: the camera (intrinsics, size, float32 position split,
    rotation, projection to its far plane) and the outputs asked of it."""

    K: np.ndarray
    width: int
    height: int
    cam_pos: np.ndarray
    cam_hi: np.ndarray
    cam_lo: np.ndarray
    R_world_cam: np.ndarray
    far: float
    clip: np.ndarray
    asked: tuple[str, ...]
    window: _Window | None = None

    @classmethod
    def of(
        cls,
        K: np.ndarray,
        width: int,
        height: int,
        T_world_cam: np.ndarray,
        asked: tuple[str, ...],
        scene_box: np.ndarray,
        window: _Window | None = None,
    ) -> _View:
        cam_pos = T_world_cam[:3, 3].copy()
        R = T_world_cam[:3, :3]
        far = Rasterizer._far(scene_box - cam_pos, R)
        cam_hi, cam_lo = _split_f32(cam_pos)
        clip = clip_from_cam(K, width, height, NEAR_M, far)
        return cls(K, width, height, cam_pos, cam_hi, cam_lo, R, far, clip, asked, window)

    def seen(self, drawn: list[tuple[MeshPart, PartBuffers]]) -> list[tuple[MeshPart, PartBuffers]]:
        """The parts of ``drawn`` whose boxes may reach the view volume — of the window's
        pixels only, with a window (the others have no fragment to draw)."""
        to_cam = np.eye(4)
        to_cam[:3, :3] = self.R_world_cam.T
        clip = self.clip
        if self.window is not None:
            clip = _window_from_clip(self.window, self.width, self.height) @ clip
        return _clip_filter(clip @ to_cam, drawn, self.cam_pos)

    def scissor(self, gl: Any) -> None:
        """Limit drawing and clearing to the window (or lift the limit)."""
        if self.window is None:
            gl.glDisable(gl.GL_SCISSOR_TEST)
            return
        rows, cols = self.window
        gl.glEnable(gl.GL_SCISSOR_TEST)
        # row r is window y r (clip_from_cam)
        gl.glScissor(cols.start, rows.start, cols.stop - cols.start, rows.stop - rows.start)

    def nearest_first(
        self, drawn: list[tuple[MeshPart, PartBuffers]]
    ) -> list[tuple[MeshPart, PartBuffers]]:
        """``drawn`` sorted by the distance from the camera to each part's box (scene
        order among equals)."""

        def distance(item: tuple[MeshPart, PartBuffers]) -> float:
            lo, hi = item[1].bounds
            return float(np.linalg.norm(np.clip(self.cam_pos, lo, hi) - self.cam_pos))

        return sorted(drawn, key=distance)

    def bind(self, program: Program) -> None:
        program.vec3("u_cam_hi", self.cam_hi)
        program.vec3("u_cam_lo", self.cam_lo)
        program.mat3("u_cam_from_world", self.R_world_cam.T)
        program.mat4("u_clip_from_cam", self.clip)


def clip_from_cam(K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """(4, 4) float64 projection from the OpenCV camera frame to GL clip space.

    Image point (u, v) = (fx·x/z + skew·y/z + cx, fy·y/z + cy) maps to window coordinates
    (u + 0.5, v + 0.5), i.e. to the centre of pixel (u, v) with row 0 at window y = 0 (the
    first row glReadPixels returns, the top of the image). Clip w = z; NDC z runs from −1
    at ``near`` to +1 at ``far``.
    """
    K = np.asarray(K, dtype=np.float64)
    fx, skew, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    P = np.zeros((4, 4))
    P[0] = [2.0 * fx / width, 2.0 * skew / width, 2.0 * (cx + 0.5) / width - 1.0, 0.0]
    P[1] = [0.0, 2.0 * fy / height, 2.0 * (cy + 0.5) / height - 1.0, 0.0]
    P[2] = [0.0, 0.0, (far + near) / (far - near), -2.0 * far * near / (far - near)]
    P[3] = [0.0, 0.0, 1.0, 0.0]
    return P


#: (rows, columns) slices of an image, bounds explicit (render.geometry.image_window).
_Window = tuple[slice, slice]


def copy_window(array: np.ndarray, output: str, window: tuple[slice, slice] | None) -> np.ndarray:
    """A fresh copy of the ``output`` (``"rgb"``, ``"depth"``, ``"labels"``) image
    ``array`` in which only the pixels of ``window`` ((rows, columns) slices; None = all)
    are kept and the others hold what an empty pixel holds (rgb 0, depth NaN, labels
    SKY)."""
    if window is None:
        return array.copy()
    out = np.full_like(array, _CLEARED[output])
    out[window] = array[window]
    return out


def _window_from_clip(window: _Window, width: int, height: int) -> np.ndarray:
    """(4, 4) map of clip space onto the clip space of the pixels of ``window`` (rows r0 ..
    r1, columns c0 .. c1): NDC x from 2·c0/W − 1 .. 2·c1/W − 1 (y likewise with rows, row r
    at window y r) to −1 .. 1; z and w unchanged."""
    rows, cols = window
    S = np.eye(4)
    for axis, (lo, hi, size) in enumerate(
        ((cols.start, cols.stop, width), (rows.start, rows.stop, height))
    ):
        a, b = 2.0 * lo / size - 1.0, 2.0 * hi / size - 1.0
        S[axis, axis] = 2.0 / (b - a)
        S[axis, 3] = -(b + a) / (b - a)
    return S


def _camera_arrays(camera: CameraLike) -> tuple[np.ndarray, int, int, np.ndarray]:
    try:
        K = np.asarray(camera.K, dtype=np.float64)
        width, height = camera.width, camera.height
        T = np.asarray(camera.T_world_cam, dtype=np.float64)
    except AttributeError as err:
        raise TypeError(
            f"camera must have K, width, height and T_world_cam (like sensors.PinholeCamera), "
            f"got {type(camera).__name__}: {err}"
        ) from err
    if int(width) != width or int(height) != height or width < 1 or height < 1:
        raise ValueError(f"camera size must be positive whole pixels, got {width!r} x {height!r}")
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera K must be a finite (3, 3) matrix with fx, fy > 0, got\n{K}")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(f"camera K must be upper triangular with K[2, 2] = 1, got\n{K}")
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"camera T_world_cam must be a finite (4, 4) pose, got {T.shape}")
    return K, int(width), int(height), T


def _check_outputs(outputs: Sequence[str] | str) -> tuple[str, ...]:
    if isinstance(outputs, str):
        outputs = (outputs,)
    asked = tuple(outputs)
    unknown = [o for o in asked if o not in SUPPORTED_OUTPUTS]
    if unknown or not asked:
        raise ValueError(
            f"outputs must be a non-empty subset of {', '.join(map(repr, SUPPORTED_OUTPUTS))}; "
            f"got {asked!r}"
        )
    return tuple(o for o in SUPPORTED_OUTPUTS if o in asked)


def _split_f32(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 (3,) → float32 high part and float32 remainder (hi + lo ≈ x to ~1e-14 m)."""
    x = np.asarray(x, dtype=np.float64)
    hi = x.astype(np.float32)
    return hi, (x - hi.astype(np.float64)).astype(np.float32)


#: What each output holds where nothing was drawn.
_CLEARED: dict[str, float] = {"rgb": 0.0, "depth": math.nan, "labels": 0}  # labels: SKY

#: Corner indices of a (2, 3) box, (8, 3): which of its two rows each coordinate takes.
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def _clip_filter(
    clip_from_rel: np.ndarray, drawn: list[tuple[MeshPart, PartBuffers]], cam_pos: np.ndarray
) -> list[tuple[MeshPart, PartBuffers]]:
    """The parts whose world boxes may reach the clip volume of ``clip_from_rel`` (4, 4),
    a projection of camera-relative world coordinates (``rel = world − cam_pos``): a part
    is dropped only when all its corners lie beyond one clip plane, tested in homogeneous
    clip space (right for perspective boxes that reach behind the camera and for
    orthographic ones, w = 1). One array operation over all parts."""
    if not drawn:
        return []
    boxes = np.stack([entry.bounds for _, entry in drawn]) - cam_pos  # (n, 2, 3)
    corners = np.stack([boxes[:, _CORNERS[:, a], a] for a in range(3)], axis=2)  # (n, 8, 3)
    h = corners @ clip_from_rel[:, :3].T + clip_from_rel[:, 3]  # (n, 8, 4)
    xyz, w = h[..., :3], h[..., 3:]
    beyond = np.all(xyz > w, axis=1) | np.all(xyz < -w, axis=1)  # (n, 3)
    keep = ~beyond.any(axis=1)
    return [item for item, k in zip(drawn, keep, strict=True) if k]


class Rasterizer:
    """OpenGL (OSMesa) renderer of colour, depth and labels for pinhole cameras.

    A :class:`render.depth.DepthRenderer`: its ``"depth"`` and ``"labels"`` keep that
    contract (camera z interpolated in float32, surfaces nearer than :data:`NEAR_M`
    clipped).

    Parameters
    ----------
    shadow_map_px:
        Sun shadow-map resolution, texels per side.
    shadow_distance_m:
        Shadows are fitted to what the camera sees within this distance of it, m.

    Creating a Rasterizer touches no GL; the process's OSMesa context
    (:func:`render.gl_context.get_context`) is created on the first :meth:`render`. Use
    one Rasterizer per process (or several; they share the context). Call :meth:`close`
    to free its GPU memory early.
    """

    def __init__(
        self,
        shadow_map_px: int = SHADOW_MAP_PX,
        shadow_distance_m: float = SHADOW_DISTANCE_M,
    ) -> None:
        if int(shadow_map_px) != shadow_map_px or not 16 <= shadow_map_px <= 16384:
            raise ValueError(
                f"shadow_map_px must be a whole number in [16, 16384], got {shadow_map_px!r}"
            )
        if not (math.isfinite(shadow_distance_m) and shadow_distance_m > NEAR_M):
            raise ValueError(f"shadow_distance_m must be > {NEAR_M} m, got {shadow_distance_m!r}")
        self.shadow_map_px = int(shadow_map_px)
        self.shadow_distance_m = float(shadow_distance_m)
        self.last_frame: FrameInfo | None = None
        self._ctx: GLContext | None = None
        self._programs: dict[tuple[str, shaders.LitFeatures | None], Program] = {}
        self._meshes = MeshBufferCache()
        self._targets: OrderedDict[tuple[int, int, int], RenderTarget] = OrderedDict()
        self._shadow_map: ShadowMap | None = None
        self._empty_vao = 0

    # -- public ----------------------------------------------------------------------

    def render(
        self,
        world: WorldState | SceneGeometry | None,
        camera: CameraLike,
        outputs: Sequence[str] = SUPPORTED_OUTPUTS,
        *,
        scene: SceneGeometry | None = None,
        lights: LightRig | None = None,
        copy: bool = True,
        window: tuple[slice, slice] | None = None,
    ) -> dict[str, np.ndarray]:
        """Render one frame.

        Parameters
        ----------
        world:
            The :class:`scenes.WorldState` (lights come from it via
            :func:`render.lights.light_rig`), or a :class:`SceneGeometry` (then ``lights``
            is needed for ``"rgb"``), or None with ``scene`` given.
        camera:
            A pinhole camera (``K``, ``width``, ``height``, ``T_world_cam``).
        outputs:
            Any non-empty subset of ``("rgb", "depth", "labels")``; only these are
            computed (without ``"rgb"`` no lighting is evaluated and no shadow pass runs).
        scene:
            The meshes to draw, used as is. Default: ``render.meshes.build_scene(world,
            [camera])`` — for a sequence of frames build it once and pass it (with
            ``render.meshes.update_scene``), so unchanged parts are not uploaded again.
        lights:
            Overrides the lights of ``world``.
        copy:
            Return fresh arrays (default). With False the arrays are the renderer's
            readback buffers, overwritten by the next render of the same size.
        window:
            (rows, columns) slices: draw and read back only these pixels, each with the
            value it has in the whole image (:meth:`render_views`); None = all.

        Returns
        -------
        dict with the asked keys only:
            ``rgb``: (H, W, 3) float32 linear radiance (relative units, >= 0).
            ``depth``: (H, W) float32 m along the optical axis, NaN where nothing was hit.
            ``labels``: (H, W) uint8 :class:`~render.geometry.Label`, ``SKY`` where nothing.
            Row 0 is the top of the image.
        """
        (frame,) = self.render_views(
            world, [camera], [outputs], scene=scene, lights=lights, copy=copy, windows=[window]
        )
        return frame

    def render_views(
        self,
        world: WorldState | SceneGeometry | None,
        cameras: Sequence[CameraLike],
        outputs: Sequence[Sequence[str]] | None = None,
        *,
        scene: SceneGeometry | None = None,
        lights: LightRig | None = None,
        copy: bool = True,
        windows: Sequence[tuple[slice, slice] | None] | None = None,
        one_pass: bool = False,
    ) -> list[dict[str, np.ndarray]]:
        """Render one frame of the same scene and lights for each of ``cameras`` (a
        stereo pair, a rig), as :meth:`render` does for one camera, with two differences:
        one sun shadow map is fitted to what all the cameras see and shared by every view
        (the views then agree on every shadow edge), and every view is drawn before any
        is read back, so the rasterizer's threads work on one view while the next is
        submitted.

        ``outputs``: one sequence per camera (default: all outputs for each).
        ``windows``: one per camera, None or (rows, columns) slices of its image: only
        those pixels are drawn and read back, each with the value it has in the whole
        image (the shadow map is still fitted to the whole views). With ``copy`` the
        other pixels are cleared (rgb 0, depth NaN, labels SKY); without it they hold
        what the readback buffer last held. ``one_pass``: a view that asks for ``rgb`` and
        more draws them all in its one lit pass, nearest parts first, as a colour-only
        view draws its colour: its ``rgb`` is then bit for bit the colour-only render's,
        and depth and labels are the nearest surface's as with the depth pre-pass, except
        where two surfaces lie within one depth-buffer step (the first drawn wins here,
        the last drawn there). The other parameters are those of :meth:`render`.
        Returns one dict per camera, in order.
        """
        if outputs is None:
            outputs = [SUPPORTED_OUTPUTS] * len(cameras)
        if len(outputs) != len(cameras) or not cameras:
            raise ValueError(
                f"render_views needs one or more cameras and one outputs sequence per "
                f"camera, got {len(cameras)} cameras and {len(outputs)} outputs"
            )
        asked_per_view = [_check_outputs(o) for o in outputs]
        asked = tuple(o for o in SUPPORTED_OUTPUTS if any(o in a for a in asked_per_view))
        if isinstance(world, SceneGeometry):
            if scene is not None:
                raise ValueError("give the scene either as the first argument or as scene=")
            scene, world = world, None
        if scene is None:
            if world is None:
                raise ValueError("render needs a WorldState or a scene= (SceneGeometry)")
            from render.meshes import build_scene

            scene = build_scene(world, list(cameras))
        want_rgb = "rgb" in asked
        rig: LightRig | None = None
        if want_rgb:
            if lights is not None:
                rig = lights
            elif world is not None:
                rig = light_rig(world)
            else:
                raise ValueError('outputs include "rgb": give a WorldState or lights= (LightRig)')
            if len(rig.spots) > shaders.MAX_SPOT_LIGHTS:
                raise ValueError(
                    f"at most {shaders.MAX_SPOT_LIGHTS} spot lights, got {len(rig.spots)}"
                )
        if windows is None:
            windows = [None] * len(cameras)
        if len(windows) != len(cameras):
            raise ValueError(
                f"windows: one per camera (or None), got {len(windows)} for {len(cameras)}"
            )
        views = []
        for cam, a, window in zip(cameras, asked_per_view, windows, strict=True):
            K, width, height, T = _camera_arrays(cam)
            checked = None if window is None else image_window(window, (height, width))
            views.append((K, width, height, T, a, checked))

        ctx = self._context()
        with ctx.lock:
            ctx.make_current()
            return self._render(ctx, scene, views, rig, copy, one_pass)

    def gl_object_counts(self) -> dict[str, int]:
        """Live GL objects this renderer owns, by kind: ``buffers``, ``vertex_arrays``,
        ``textures``, ``renderbuffers``, ``framebuffers``, ``programs``."""
        meshes = self._meshes.counts()
        shadow = 1 if self._shadow_map is not None else 0
        return {
            "buffers": meshes["buffers"],
            "vertex_arrays": meshes["vertex_arrays"] + (1 if self._empty_vao else 0),
            "textures": shadow,
            "renderbuffers": sum(len(t.renderbuffers) for t in self._targets.values()),
            "framebuffers": len(self._targets) + shadow,
            "programs": len(self._programs),
        }

    def close(self) -> None:
        """Free every GL object of this renderer (it can render again afterwards)."""
        if self._ctx is None:
            return
        ctx = self._ctx
        with ctx.lock:
            ctx.make_current()
            gl = ctx.gl
            self._meshes.clear(gl)
            for target in self._targets.values():
                target.delete(gl)
            self._targets.clear()
            if self._shadow_map is not None:
                self._shadow_map.delete(gl)
                self._shadow_map = None
            if self._empty_vao:
                gl.glDeleteVertexArrays(1, [self._empty_vao])
                self._empty_vao = 0
            for program in self._programs.values():
                program.delete()
            self._programs.clear()

    def __enter__(self) -> Rasterizer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- frame -----------------------------------------------------------------------

    def _render(
        self,
        ctx: GLContext,
        scene: SceneGeometry,
        views: list[tuple[np.ndarray, int, int, np.ndarray, tuple[str, ...], _Window | None]],
        rig: LightRig | None,
        copy: bool,
        one_pass_all: bool = False,
    ) -> list[dict[str, np.ndarray]]:
        gl = ctx.gl
        uploads, freed = self._meshes.sync(gl, scene.parts)
        drawn = [(part, self._meshes[part]) for part in scene.parts]
        drawn = [(part, entry) for part, entry in drawn if entry.n_indices]
        box = self._scene_box([entry for _, entry in drawn])
        frames = [_View.of(*view[:5], box, view[5]) for view in views]

        gl.glDisable(gl.GL_SCISSOR_TEST)
        shadow: ShadowFit | None = None
        lit = [view for view in frames if "rgb" in view.asked]
        casters = [(part, entry) for part, entry in drawn if part.name not in SHADOWLESS_PARTS]
        if rig is not None and rig.has_sun and rig.shadows and casters and lit:
            caster_box = self._scene_box([entry for _, entry in casters])
            shadow = self._shadow_pass(gl, casters, lit, caster_box, rig)

        targets = []
        for slot, view in enumerate(frames):
            target = self._target(gl, view.width, view.height, slot)
            targets.append(target)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, target.fbo)
            gl.glViewport(0, 0, view.width, view.height)
            gl.glDisable(gl.GL_BLEND)
            gl.glDisable(gl.GL_CULL_FACE)
            gl.glEnable(gl.GL_DEPTH_TEST)
            gl.glDepthFunc(gl.GL_LESS)
            gl.glDepthMask(gl.GL_TRUE)
            self._draw_buffers(gl, view.asked)
            view.scissor(gl)
            gl.glClearBufferfv(gl.GL_DEPTH, 0, np.array([1.0], dtype=np.float32))
            gl.glClearBufferfv(gl.GL_COLOR, 0, np.zeros(4, dtype=np.float32))
            gl.glClearBufferfv(gl.GL_COLOR, 1, np.full(4, np.nan, dtype=np.float32))
            gl.glClearBufferuiv(gl.GL_COLOR, 2, np.zeros(4, dtype=np.uint32))

            seen = view.seen(drawn)
            shaded = rig is not None and "rgb" in view.asked
            one_pass = shaded and (view.asked == ("rgb",) or one_pass_all)
            variants = 0
            if one_pass:
                # Colour alone: one lit pass, nearest parts first, so the depth test rejects
                # most hidden fragments before they are shaded; every pixel ends with the
                # nearest surface's radiance, as with the depth pre-pass below (where two
                # parts lie within one depth-buffer step the first drawn wins here, the
                # last shaded there).
                seen = view.nearest_first(seen)
            else:
                # Depth and labels (the whole job without "rgb"): the first surface along
                # each pixel's ray wins (GL_LESS; scene order on exact ties).
                self._cheap_pass(gl, seen, view)
            if shaded:
                assert rig is not None
                if not one_pass:
                    # Shade each visible pixel once: GL_EQUAL against the depth just
                    # written, so overdraw costs only the cheap pass. Both passes run
                    # SCENE_VERTEX, whose gl_Position is invariant, so their depths are
                    # bit-identical.
                    gl.glDepthFunc(gl.GL_EQUAL)
                    gl.glDepthMask(gl.GL_FALSE)
                    self._draw_buffers(gl, ("rgb",))
                view_shadow = None if shadow is None else shadow.seen_from(view.cam_pos)
                variants = self._lit_pass(gl, seen, view, rig, view_shadow)
                self._draw_buffers(gl, ("rgb",))  # the sky writes colour only
                gl.glDepthFunc(gl.GL_LEQUAL)
                gl.glDepthMask(gl.GL_FALSE)
                self._sky_pass(gl, rig, view.K, view.R_world_cam)
            gl.glDepthMask(gl.GL_TRUE)
            gl.glDepthFunc(gl.GL_LESS)
            self.last_frame = FrameInfo(
                outputs=view.asked,
                program="lit" if shaded else "cheap",
                lit_variants=variants,
                shadow_pass=shadow is not None and shaded,
                sky_pass=shaded,
                uploads=uploads,
                freed=freed,
                draws=len(drawn),
                near_m=NEAR_M,
                far_m=view.far,
                shadow_texel_m=shadow.texel_m if shadow is not None else math.nan,
            )

        gl.glDisable(gl.GL_SCISSOR_TEST)
        out = []
        for target, view in zip(targets, frames, strict=True):
            arrays = {}
            for name in view.asked:
                array = target.read(gl, name, view.window)
                arrays[name] = copy_window(array, name, view.window) if copy else array
            out.append(arrays)
        gl.glBindVertexArray(0)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        return out

    @staticmethod
    def _draw_buffers(gl: Any, outputs: tuple[str, ...]) -> None:
        """Route fragment outputs 0-2 to the attachments of ``outputs`` (others dropped)."""
        slots = [
            gl.GL_COLOR_ATTACHMENT0 + i if name in outputs else gl.GL_NONE
            for i, name in enumerate(SUPPORTED_OUTPUTS)
        ]
        gl.glDrawBuffers(3, np.array(slots, dtype=np.uint32))

    def _cheap_pass(self, gl: Any, drawn: list[tuple[MeshPart, PartBuffers]], view: _View) -> None:
        """Depth and label of every part, no lighting."""
        program = self._program(gl, "cheap")
        program.use()
        view.bind(program)
        label = -1
        for part, entry in drawn:
            if int(part.label) != label:
                label = int(part.label)
                program.u1("u_label", label)
            entry.draw(gl)

    def _lit_pass(
        self,
        gl: Any,
        drawn: list[tuple[MeshPart, PartBuffers]],
        view: _View,
        rig: LightRig,
        shadow: ShadowFit | None,
    ) -> int:
        """Radiance of every part, grouped by shader variant; returns the variant count."""
        groups: dict[shaders.LitFeatures, list[tuple[MeshPart, PartBuffers]]] = {}
        for part, entry in drawn:
            material = MATERIALS[part.material]
            features = shaders.LitFeatures(
                texture=shaders.TEXTURE_CODES.get(material.texture, 0),
                specular=material.specular > 0.0,
                sun=rig.has_sun,
                shadows=shadow is not None,
                spots=len(rig.spots),
                fog=rig.fog_density_per_m > 0.0,
            )
            groups.setdefault(features, []).append((part, entry))
        for features, members in groups.items():
            program = self._program(gl, "lit", features)
            program.use()
            view.bind(program)
            self._set_lights(gl, program, rig, shadow, view.cam_pos)
            current = ""
            label = -1
            for part, entry in members:
                if int(part.label) != label:
                    label = int(part.label)
                    program.u1("u_label", label)
                if part.material != current:
                    current = part.material
                    material = MATERIALS[current]
                    program.vec3("u_albedo", material.albedo)
                    program.f1("u_specular", material.specular)
                    program.f1("u_shininess", material.shininess)
                    program.f1("u_texture_scale_m", material.texture_scale_m)
                entry.draw(gl)
        return len(groups)

    def _set_lights(
        self,
        gl: Any,
        program: Program,
        rig: LightRig,
        shadow: ShadowFit | None,
        cam_pos: np.ndarray,
    ) -> None:
        program.vec3("u_sun_dir", rig.sun_direction_world)
        program.vec3("u_sun_rgb", rig.sun_rgb if rig.has_sun else (0.0, 0.0, 0.0))
        if shadow is not None and self._shadow_map is not None:
            gl.glActiveTexture(gl.GL_TEXTURE0)
            gl.glBindTexture(gl.GL_TEXTURE_2D, self._shadow_map.texture)
            program.i1("u_shadow_map", 0)
            program.mat4("u_shadow_from_rel", _CLIP_TO_UNIT @ shadow.clip_from_rel)
            program.f1("u_shadow_texel_m", shadow.texel_m)
            program.f1("u_shadow_depth_m", shadow.depth_range_m)
        program.vec3("u_ambient_up", rig.ambient_up_rgb)
        program.vec3("u_ambient_down", rig.ambient_down_rgb)
        if rig.spots:
            program.vec3("u_spot_pos", [s.position_world_m - cam_pos for s in rig.spots])
            program.vec3("u_spot_dir", [s.direction_world for s in rig.spots])
            program.vec3("u_spot_rgb", [s.radiance_rgb for s in rig.spots])
            program.vec2(
                "u_spot_cos",
                [
                    (
                        math.cos(math.radians(s.cone_half_angle_deg)),
                        math.cos(math.radians(s.inner_half_angle_deg)),
                    )
                    for s in rig.spots
                ],
            )
        if rig.fog_density_per_m > 0.0:
            program.f1("u_fog_density", rig.fog_density_per_m)
            program.vec3("u_fog_rgb", rig.fog_rgb)
            program.vec3("u_fog_sun_rgb", rig.fog_sun_rgb if rig.has_sun else (0.0, 0.0, 0.0))
            program.f1("u_fog_sun_exponent", rig.fog_sun_exponent)

    def _sky_pass(self, gl: Any, rig: LightRig, K: np.ndarray, R_world_cam: np.ndarray) -> None:
        """Sky radiance on the pixels no geometry covered (depth test GL_LEQUAL at the far
        plane against the cleared depth)."""
        sky = self._program(gl, "sky")
        sky.use()
        sky.mat3("u_world_from_pixel", R_world_cam @ np.linalg.inv(K))
        sky.vec3("u_zenith_rgb", rig.sky_zenith_rgb)
        sky.vec3("u_horizon_rgb", rig.sky_horizon_rgb)
        sky.vec3("u_ground_rgb", rig.sky_ground_rgb)
        sky.vec3("u_sun_dir", rig.sun_direction_world)
        sun_up = rig.has_sun
        sky.f1("u_sun_disc_cos", math.cos(math.radians(rig.sun_disc_radius_deg)))
        sky.vec3("u_sun_disc_rgb", rig.sun_disc_rgb if sun_up else (0.0, 0.0, 0.0))
        sky.vec3("u_sun_glow_rgb", rig.sun_glow_rgb if sun_up else (0.0, 0.0, 0.0))
        sky.f1("u_sun_glow_exponent", rig.sun_glow_exponent)
        if not self._empty_vao:
            self._empty_vao = int(gl.glGenVertexArrays(1))
        gl.glBindVertexArray(self._empty_vao)
        gl.glDrawArrays(gl.GL_TRIANGLES, 0, 3)

    def _shadow_pass(
        self,
        gl: Any,
        drawn: list[tuple[MeshPart, PartBuffers]],
        views: list[_View],
        box: np.ndarray,
        rig: LightRig,
    ) -> ShadowFit | None:
        """Render the sun's shadow map fitted to the region the views see, relative to
        the first view (None: nothing seen)."""
        view = views[0]
        box_rel = box - view.cam_pos
        visible = np.concatenate(
            [
                visible_region_points(
                    v.K, v.width, v.height, v.R_world_cam, box - v.cam_pos, NEAR_M,
                    self.shadow_distance_m,
                ) + (v.cam_pos - view.cam_pos)
                for v in views
            ]
        )  # fmt: skip
        if len(visible) == 0:
            return None
        fit = fit_sun_shadow(rig.sun_direction_world, visible, box_rel, self.shadow_map_px)
        fit = dataclasses.replace(fit, anchor_world_m=view.cam_pos)
        if self._shadow_map is None:
            self._shadow_map = ShadowMap.create(gl, self.shadow_map_px)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._shadow_map.fbo)
        gl.glViewport(0, 0, self.shadow_map_px, self.shadow_map_px)
        gl.glEnable(gl.GL_DEPTH_TEST)
        gl.glDepthFunc(gl.GL_LESS)
        gl.glDepthMask(gl.GL_TRUE)
        gl.glClearBufferfv(gl.GL_DEPTH, 0, np.array([1.0], dtype=np.float32))
        gl.glEnable(gl.GL_POLYGON_OFFSET_FILL)
        gl.glPolygonOffset(*SHADOW_POLYGON_OFFSET)
        program = self._program(gl, "shadow")
        program.use()
        program.vec3("u_cam_hi", view.cam_hi)
        program.vec3("u_cam_lo", view.cam_lo)
        program.mat4("u_clip_from_rel", fit.clip_from_rel)
        for _, entry in _clip_filter(fit.clip_from_rel, drawn, view.cam_pos):
            entry.draw(gl)
        gl.glDisable(gl.GL_POLYGON_OFFSET_FILL)
        return fit

    # -- resources -------------------------------------------------------------------

    def _context(self) -> GLContext:
        if self._ctx is None:
            self._ctx = get_context()
        return self._ctx

    def _program(self, gl: Any, name: str, features: shaders.LitFeatures | None = None) -> Program:
        key = (name, features)
        program = self._programs.get(key)
        if program is None:
            if name == "lit":
                vertex = shaders.SCENE_VERTEX
                fragment = shaders.lit_fragment(features or shaders.LitFeatures())
            else:
                vertex, fragment = {
                    "cheap": (shaders.SCENE_VERTEX, shaders.CHEAP_FRAGMENT),
                    "shadow": (shaders.SHADOW_VERTEX, shaders.SHADOW_FRAGMENT),
                    "sky": (shaders.SKY_VERTEX, shaders.SKY_FRAGMENT),
                }[name]
            program = Program(gl, name, vertex, fragment)
            self._programs[key] = program
        return program

    def _target(self, gl: Any, width: int, height: int, slot: int = 0) -> RenderTarget:
        """The render target of view ``slot`` of a frame at this size."""
        key = (width, height, slot)
        target = self._targets.get(key)
        if target is None:
            while len(self._targets) >= MAX_TARGETS:
                _, oldest = self._targets.popitem(last=False)
                oldest.delete(gl)
            target = self._targets[key] = RenderTarget.create(gl, width, height)
        self._targets.move_to_end(key)
        return target

    @staticmethod
    def _scene_box(entries: list[PartBuffers]) -> np.ndarray:
        if not entries:
            return np.zeros((2, 3))
        stacked = np.stack([e.bounds for e in entries])
        return np.stack([stacked[:, 0].min(axis=0), stacked[:, 1].max(axis=0)])

    @staticmethod
    def _far(box_rel: np.ndarray, R_world_cam: np.ndarray) -> float:
        """Far plane: just beyond the scene box's farthest corner along the axis."""
        z = box_corners(box_rel) @ R_world_cam[:, 2]
        return max(float(z.max()) * FAR_MARGIN, 10.0 * NEAR_M, NEAR_M + 1.0)


if TYPE_CHECKING:
    # The depth renderer's contract, checked by mypy.
    _DEPTH_RENDERER: type[DepthRenderer] = Rasterizer
