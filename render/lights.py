"""Light parameters of a frame: sun, sky, fog and spot lights from a :class:`WorldState`.

:func:`light_rig` turns the world's :class:`~scenes.world.LightingSpec` (kind plus
continuous parameters) and the vehicle poses into a :class:`LightRig`, the plain numbers
the rasterizer's shaders take. Radiances are linear relative units (a white diffuse
surface facing a sun of 1.0 reads 1.0, so the reflected radiance of a Lambertian surface
of albedo a under irradiance-equivalent E at incidence θ is ``a · E · cos θ``).

Light models by ``kind`` (seed section 3.3.2, "Lighting condition"):

``day``
    Sun (white) with shadow mapping, hemispheric sky ambient, a blue sky gradient and a
    small bright sun disc; fog only if ``fog_density_per_m`` > 0.
``overcast_rain``
    No direct sun whatever ``sun_radiance`` says: diffuse grey sky ambient only (weak
    contrast) and exponential distance fog toward the horizon colour.
``night``
    No sun; the combine's headlights, the auger light at the boot looking down and the
    tractor's head and rear work lights, each a spot light of ``lamp_radiance`` (at 1 m;
    inverse-square falloff) with a smooth cone edge, plus a faint sky.
``dusk_dust``
    A low, reddened sun with shadows; the sun disc and its glow are far brighter than the
    lit cart (large dynamic range, seed Fig. 3.30) and haze scatters toward the sun.

Lamps are added in any kind when ``lamp_radiance`` > 0. Spot lights cast no shadows.

The sun's shadow map is fitted per frame to what the camera sees (:func:`fit_sun_shadow`
over :func:`visible_region_points`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scenes.world import LightingSpec, WorldState

RGB = tuple[float, float, float]

# --- Constants (all chosen; relative linear radiance units) -------------------------------

#: Fraction of the sky ambient (plus sunlit ground) reaching a downward-facing surface:
#: the albedo of dry soil and stubble, ~0.2-0.3.
GROUND_ALBEDO = 0.25

#: Sun colour per kind (multiplies ``sun_radiance``). Dusk light is reddened by the long
#: path through the atmosphere ("the whole image has a warm tone", seed Fig. 3.30a).
SUN_TINT: dict[str, RGB] = {
    "day": (1.0, 1.0, 1.0),
    "overcast_rain": (1.0, 1.0, 1.0),
    "night": (1.0, 1.0, 1.0),
    "dusk_dust": (1.0, 0.70, 0.45),
}

#: Sky ambient colour per kind (multiplies ``sky_radiance``): what an upward-facing white
#: surface reads under the sky alone.
AMBIENT_TINT: dict[str, RGB] = {
    "day": (0.90, 1.00, 1.15),
    "overcast_rain": (1.0, 1.0, 1.0),
    "night": (0.80, 0.90, 1.20),
    "dusk_dust": (0.95, 0.85, 0.95),
}

#: Sky radiance seen directly, at the zenith and at the horizon (multiplies sky_radiance).
SKY_ZENITH_TINT: dict[str, RGB] = {
    "day": (0.45, 0.65, 1.15),
    "overcast_rain": (0.85, 0.87, 0.90),
    "night": (0.50, 0.60, 1.00),
    "dusk_dust": (0.45, 0.50, 0.85),
}
SKY_HORIZON_TINT: dict[str, RGB] = {
    "day": (1.05, 1.10, 1.20),
    "overcast_rain": (1.15, 1.15, 1.15),
    "night": (1.00, 1.00, 1.10),
    "dusk_dust": (1.80, 1.20, 0.75),
}

#: Angular radius of the drawn sun disc, deg (the real sun is 0.27°; doubled so that it
#: spans a few pixels of a 130° camera).
SUN_DISC_RADIUS_DEG = 0.5

#: Radiance of the sun disc per unit ``sun_radiance`` (far above any lit surface, which
#: reads at most ~1; a camera exposed for the cart clips it).
SUN_DISC_GAIN = 200.0

#: Glow around the sun seen in the sky, per unit sun radiance (times the sun tint), and
#: the exponent of its ``cos^n`` falloff: a tight aureole by day, a bright wide one in
#: dusty dusk air (peak ~25x the lit cart).
SUN_GLOW: dict[str, tuple[float, float]] = {
    "day": (1.0, 400.0),
    "overcast_rain": (0.0, 1.0),
    "night": (0.0, 1.0),
    "dusk_dust": (10.0, 120.0),
}

#: Forward scattering of sunlight by haze and fog (adds to the fog colour toward the
#: sun): strength per unit sun radiance and ``cos^n`` exponent.
FOG_SUN_SCATTER: dict[str, tuple[float, float]] = {
    "day": (0.5, 8.0),
    "overcast_rain": (0.0, 1.0),
    "night": (0.0, 1.0),
    "dusk_dust": (2.0, 6.0),
}

#: Colour of the lamps (halogen/LED work lights, slightly warm).
LAMP_TINT: RGB = (1.0, 0.95, 0.85)

#: The cone edge of a spot light ramps smoothly from the full half-angle (0) down to this
#: fraction of it (full intensity).
LAMP_INNER_FRACTION = 0.75


@dataclass(frozen=True)
class LampMount:
    """A lamp fixed to a vehicle, as fractions of the vehicle's size.

    ``xyz_fraction``: position in the vehicle frame (x forward, y left, z up, origin at the
    GNSS antenna on the ground) in units of (length, width, height). ``yaw_deg``: heading
    of the beam from the vehicle's +x toward +y; ``pitch_deg``: beam tilt below horizontal.
    """

    name: str
    xyz_fraction: tuple[float, float, float]
    yaw_deg: float
    pitch_deg: float


#: Combine lamps (chosen): two headlights just ahead of the cab roof's front edge (the
#: built-in cab of render.vehicles ends at x = 0.25 L, its roof at z = H), aimed ahead
#: and down over the header.
COMBINE_LAMPS: tuple[LampMount, ...] = (
    LampMount("combine.headlight_left", (0.27, 0.25, 0.97), 0.0, 20.0),
    LampMount("combine.headlight_right", (0.27, -0.25, 0.97), 0.0, 20.0),
)

#: Tractor lamps (chosen): two headlights just ahead of the nose (x = 0.78 L in
#: render.vehicles), two rear work lights on the cab roof's back edge aimed back and down
#: at the hitch and the cart.
TRACTOR_LAMPS: tuple[LampMount, ...] = (
    LampMount("tractor.headlight_left", (0.80, 0.15, 0.50), 0.0, 8.0),
    LampMount("tractor.headlight_right", (0.80, -0.15, 0.50), 0.0, 8.0),
    LampMount("tractor.work_light_left", (-0.16, 0.30, 1.0), 180.0, 35.0),
    LampMount("tractor.work_light_right", (-0.16, -0.30, 1.0), 180.0, 35.0),
)

#: Rays per image side (u, v) sampled to fit the shadow map to the visible region.
SHADOW_FIT_RAYS = (33, 19)

#: The auger light sits this far above the boot and looks straight down, m (chosen).
AUGER_LIGHT_ABOVE_BOOT_M = 0.3


@dataclass(frozen=True, eq=False)
class SpotLight:
    """A spot light.

    ``position_world_m``: (3,) float64, m. ``direction_world``: (3,) float64 unit beam
    axis. ``radiance_rgb``: radiance-equivalent on the axis at 1 m (falls off with the
    square of distance). ``cone_half_angle_deg``: outer edge (zero light beyond);
    ``inner_half_angle_deg``: full intensity within; smoothstep between.
    """

    name: str
    position_world_m: np.ndarray
    direction_world: np.ndarray
    radiance_rgb: RGB
    cone_half_angle_deg: float
    inner_half_angle_deg: float

    def __post_init__(self) -> None:
        p = np.asarray(self.position_world_m, dtype=np.float64).reshape(3)
        d = np.asarray(self.direction_world, dtype=np.float64).reshape(3)
        norm = float(np.linalg.norm(d))
        if not norm > 0 or not np.all(np.isfinite(d)):
            raise ValueError(f"spot {self.name!r}: direction_world must be non-zero, got {d}")
        if not 0.0 <= self.inner_half_angle_deg < self.cone_half_angle_deg < 90.0:
            raise ValueError(
                f"spot {self.name!r}: need 0 <= inner_half_angle_deg < cone_half_angle_deg < 90,"
                f" got {self.inner_half_angle_deg!r} and {self.cone_half_angle_deg!r}"
            )
        object.__setattr__(self, "position_world_m", p)
        object.__setattr__(self, "direction_world", d / norm)

    def irradiance(self, points_world: np.ndarray, normals_world: np.ndarray) -> np.ndarray:
        """(n, 3) float64 irradiance-equivalent at points (n, 3) with unit normals (n, 3):
        ``radiance · cone · max(n·l, 0) / d²`` — the same model as the shader."""
        to_light = self.position_world_m - np.asarray(points_world, dtype=np.float64)
        d2 = np.maximum(np.sum(to_light**2, axis=1), 1e-4)
        light_dir = to_light / np.sqrt(d2)[:, None]
        cos_axis = -light_dir @ self.direction_world
        lo = math.cos(math.radians(self.cone_half_angle_deg))
        hi = math.cos(math.radians(self.inner_half_angle_deg))
        t = np.clip((cos_axis - lo) / (hi - lo), 0.0, 1.0)
        cone = t * t * (3.0 - 2.0 * t)
        n_dot_l = np.maximum(np.sum(np.asarray(normals_world) * light_dir, axis=1), 0.0)
        return (cone * n_dot_l / d2)[:, None] * np.asarray(self.radiance_rgb)[None, :]


@dataclass(frozen=True, eq=False)
class LightRig:
    """Every light parameter the rasterizer needs for one frame (linear radiance units).

    Attributes
    ----------
    kind:
        The lighting kind it came from (``"day"``, ``"overcast_rain"``, ``"night"``,
        ``"dusk_dust"``, or anything for a hand-made rig).
    sun_direction_world:
        (3,) float64 unit vector toward the sun.
    sun_rgb:
        Irradiance-equivalent of direct sun; all zero = no sun (no shadow pass).
    shadows:
        Whether the sun casts shadow-mapped shadows.
    ambient_up_rgb, ambient_down_rgb:
        Hemispheric ambient: what a white surface facing straight up / down reads; a
        normal with vertical component n_z gets ``mix(down, up, (1 + n_z) / 2)``.
    sky_zenith_rgb, sky_horizon_rgb, sky_ground_rgb:
        Sky radiance at the zenith and the horizon (square-root blend in elevation) and
        below the horizon (where no ground was drawn).
    sun_disc_rgb, sun_disc_radius_deg:
        Radiance and angular radius of the sun disc (zero = not drawn).
    sun_glow_rgb, sun_glow_exponent:
        Aureole ``glow · max(cos γ, 0)^exponent`` added to the sky at angle γ from the sun.
    fog_density_per_m, fog_rgb:
        Exponential distance fog: surfaces at distance d keep ``exp(-density · d)`` of
        their radiance and gain the rest of the fog colour.
    fog_sun_rgb, fog_sun_exponent:
        Forward scattering added to the fog colour toward the sun.
    spots:
        Spot lights (at most :data:`render.shaders.MAX_SPOT_LIGHTS`).
    """

    kind: str
    sun_direction_world: np.ndarray
    sun_rgb: RGB
    shadows: bool
    ambient_up_rgb: RGB
    ambient_down_rgb: RGB
    sky_zenith_rgb: RGB
    sky_horizon_rgb: RGB
    sky_ground_rgb: RGB
    sun_disc_rgb: RGB = (0.0, 0.0, 0.0)
    sun_disc_radius_deg: float = SUN_DISC_RADIUS_DEG
    sun_glow_rgb: RGB = (0.0, 0.0, 0.0)
    sun_glow_exponent: float = 1.0
    fog_density_per_m: float = 0.0
    fog_rgb: RGB = (0.0, 0.0, 0.0)
    fog_sun_rgb: RGB = (0.0, 0.0, 0.0)
    fog_sun_exponent: float = 1.0
    spots: tuple[SpotLight, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        d = np.asarray(self.sun_direction_world, dtype=np.float64).reshape(3)
        norm = float(np.linalg.norm(d))
        if not norm > 0:
            raise ValueError(f"sun_direction_world must be non-zero, got {d}")
        object.__setattr__(self, "sun_direction_world", d / norm)
        if self.fog_density_per_m < 0:
            raise ValueError(f"fog_density_per_m must be >= 0, got {self.fog_density_per_m!r}")

    @property
    def has_sun(self) -> bool:
        """Direct sunlight reaches the scene (sun above the horizon and not black)."""
        return max(self.sun_rgb) > 0.0 and float(self.sun_direction_world[2]) > 0.0

    def ambient(self, normal_z: float | np.ndarray) -> np.ndarray:
        """(..., 3) float64 hemispheric ambient for normals with vertical component n_z."""
        w = 0.5 + 0.5 * np.asarray(normal_z, dtype=np.float64)[..., None]
        return np.asarray(self.ambient_down_rgb) * (1.0 - w) + np.asarray(self.ambient_up_rgb) * w


def _scale(tint: RGB, k: float) -> RGB:
    return (tint[0] * k, tint[1] * k, tint[2] * k)


def _lamp_pose(
    mount: LampMount, T_world_vehicle: np.ndarray, size_lwh: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(T_world_vehicle, dtype=np.float64)
    local = np.asarray(mount.xyz_fraction) * np.asarray(size_lwh)
    yaw, pitch = math.radians(mount.yaw_deg), math.radians(mount.pitch_deg)
    beam = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)]
    )
    return T[:3, :3] @ local + T[:3, 3], T[:3, :3] @ beam


def lamps(world: WorldState, radiance: float, cone_deg: float) -> tuple[SpotLight, ...]:
    """The night lamps of ``world``: combine headlights, the auger light at the boot
    looking down, tractor head and rear work lights, placed from the vehicle poses."""
    rgb = _scale(LAMP_TINT, radiance)
    inner = LAMP_INNER_FRACTION * cone_deg
    out: list[SpotLight] = []
    combine, tractor = world.combine, world.tractor
    for mounts, T, size in (
        (
            COMBINE_LAMPS,
            world.T_world_combine,
            (combine.length_m, combine.width_m, combine.height_m),
        ),
        (
            TRACTOR_LAMPS,
            world.T_world_tractor,
            (tractor.length_m, tractor.width_m, tractor.height_m),
        ),
    ):
        for mount in mounts:
            position, direction = _lamp_pose(mount, T, size)
            out.append(SpotLight(mount.name, position, direction, rgb, cone_deg, inner))
    boot = np.asarray(world.boot_world_m, dtype=np.float64)
    out.insert(
        len(COMBINE_LAMPS),
        SpotLight(
            "auger.light",
            boot + np.array([0.0, 0.0, AUGER_LIGHT_ABOVE_BOOT_M]),
            np.array([0.0, 0.0, -1.0]),
            rgb,
            cone_deg,
            inner,
        ),
    )
    return tuple(out)


def rig_from_spec(spec: LightingSpec, spots: tuple[SpotLight, ...] = ()) -> LightRig:
    """The :class:`LightRig` of a lighting spec, with the given spot lights."""
    kind = spec.kind
    if kind not in SUN_TINT:
        raise ValueError(f"lighting kind must be one of {', '.join(SUN_TINT)}, got {kind!r}")
    sun_dir = spec.sun_direction_world()
    sun_on = kind in ("day", "dusk_dust") and spec.sun_radiance > 0 and sun_dir[2] > 0
    sun_rgb = _scale(SUN_TINT[kind], spec.sun_radiance) if sun_on else (0.0, 0.0, 0.0)
    sky = spec.sky_radiance
    ambient_up = _scale(AMBIENT_TINT[kind], sky)
    sun_on_ground = max(float(sun_dir[2]), 0.0) if sun_on else 0.0
    ambient_down = tuple(
        GROUND_ALBEDO * (a + s * sun_on_ground) for a, s in zip(ambient_up, sun_rgb, strict=True)
    )
    horizon = _scale(SKY_HORIZON_TINT[kind], sky)
    glow, glow_exp = SUN_GLOW[kind]
    scatter, scatter_exp = FOG_SUN_SCATTER[kind]
    return LightRig(
        kind=kind,
        sun_direction_world=sun_dir,
        sun_rgb=sun_rgb,
        shadows=sun_on,
        ambient_up_rgb=ambient_up,
        ambient_down_rgb=(ambient_down[0], ambient_down[1], ambient_down[2]),
        sky_zenith_rgb=_scale(SKY_ZENITH_TINT[kind], sky),
        sky_horizon_rgb=horizon,
        sky_ground_rgb=_scale(horizon, 0.5),
        sun_disc_rgb=_scale(sun_rgb, SUN_DISC_GAIN),
        sun_disc_radius_deg=SUN_DISC_RADIUS_DEG,
        sun_glow_rgb=_scale(sun_rgb, glow),
        sun_glow_exponent=glow_exp,
        fog_density_per_m=spec.fog_density_per_m,
        fog_rgb=horizon,
        fog_sun_rgb=_scale(sun_rgb, scatter),
        fog_sun_exponent=scatter_exp,
        spots=spots,
    )


def light_rig(world: WorldState) -> LightRig:
    """The lights of ``world``: its lighting spec plus, when ``lamp_radiance`` > 0, the
    vehicle lamps (:func:`lamps`)."""
    spec = world.lighting
    spots = lamps(world, spec.lamp_radiance, spec.lamp_cone_deg) if spec.lamp_radiance > 0 else ()
    return rig_from_spec(spec, spots)


# --- Sun shadow projection ------------------------------------------------------------------


def box_corners(box: np.ndarray) -> np.ndarray:
    """(8, 3) corners of a (2, 3) box."""
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.stack([box[idx[:, a], a] for a in range(3)], axis=1)


def _ray_box(
    origin: np.ndarray, dirs: np.ndarray, box: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: (n,) entry and exit parameters of rays ``origin + t·dirs`` in ``box``."""
    t_lo = np.full(len(dirs), -np.inf)
    t_hi = np.full(len(dirs), np.inf)
    for a in range(3):
        d = dirs[:, a]
        parallel = np.abs(d) < 1e-12
        inside = (box[0, a] <= origin[a]) & (origin[a] <= box[1, a])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (box[0, a] - origin[a]) / d
            t1 = (box[1, a] - origin[a]) / d
        near = np.where(parallel, -np.inf if inside else np.inf, np.minimum(t0, t1))
        far = np.where(parallel, np.inf if inside else -np.inf, np.maximum(t0, t1))
        t_lo = np.maximum(t_lo, near)
        t_hi = np.minimum(t_hi, far)
    return t_lo, t_hi


def visible_region_points(
    K: np.ndarray,
    width: int,
    height: int,
    R_world_cam: np.ndarray,
    box_rel: np.ndarray,
    near: float,
    distance: float,
) -> np.ndarray:
    """(k, 3) float64 points (world frame, relative to the camera, m) whose convex hull
    approximates the part of ``box_rel`` (2, 3) the camera sees beyond ``near`` (along
    its axis) and within ``distance`` of the optical centre: where a grid of pixel rays
    (image border included) enter and leave that region, plus the box corners inside it.
    k may be 0. (A radial limit keeps wide-angle cameras from fitting the map to a
    region far wider than it is deep.)"""
    K = np.asarray(K, dtype=np.float64)
    fx, skew, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    u = np.linspace(-0.5, width - 0.5, SHADOW_FIT_RAYS[0])
    v = np.linspace(-0.5, height - 0.5, SHADOW_FIT_RAYS[1])
    uu, vv = np.meshgrid(u, v)
    y = (vv.ravel() - cy) / fy
    x = (uu.ravel() - cx - skew * y) / fx
    dirs = np.stack([x, y, np.ones_like(x)], axis=1) @ R_world_cam.T  # z_cam = t
    t_lo, t_hi = _ray_box(np.zeros(3), dirs, box_rel)
    t_lo = np.maximum(t_lo, near)
    t_hi = np.minimum(t_hi, distance / np.linalg.norm(dirs, axis=1))
    ok = t_lo <= t_hi
    points = [dirs[ok] * t_lo[ok, None], dirs[ok] * t_hi[ok, None]]
    corners = box_corners(box_rel)
    cam = corners @ R_world_cam  # world -> camera: R^T p
    with np.errstate(divide="ignore", invalid="ignore"):
        pu = fx * cam[:, 0] / cam[:, 2] + skew * cam[:, 1] / cam[:, 2] + cx
        pv = fy * cam[:, 1] / cam[:, 2] + cy
    inside = (
        (cam[:, 2] >= near)
        & (np.linalg.norm(cam, axis=1) <= distance)
        & (pu >= -0.5)
        & (pu <= width - 0.5)
        & (pv >= -0.5)
        & (pv <= height - 0.5)
    )
    points.append(corners[inside])
    return np.concatenate(points, axis=0)


@dataclass(frozen=True)
class ShadowFit:
    """An orthographic sun projection in camera-relative world coordinates.

    ``clip_from_rel``: (4, 4) float64, rel → light clip space. ``texel_m``: world size of
    one texel (the larger side). ``depth_range_m``: world depth the map spans.
    ``anchor_world_m``: (3,) the camera position rel is relative to (None: not recorded).
    """

    clip_from_rel: np.ndarray
    texel_m: float
    depth_range_m: float
    anchor_world_m: np.ndarray | None = None

    def seen_from(self, cam_pos_world_m: np.ndarray) -> ShadowFit:
        """The same projection in coordinates relative to another camera position (3,)
        m: rel' = rel − (cam − anchor). Itself when that is the anchor (or none is set)."""
        cam = np.asarray(cam_pos_world_m, dtype=np.float64)
        if self.anchor_world_m is None or np.array_equal(cam, self.anchor_world_m):
            return self
        shift = np.eye(4)
        shift[:3, 3] = cam - self.anchor_world_m
        return dataclasses.replace(
            self, clip_from_rel=self.clip_from_rel @ shift, anchor_world_m=cam
        )


def fit_sun_shadow(
    sun_direction_world: np.ndarray,
    visible_rel: np.ndarray,
    casters_box_rel: np.ndarray,
    size_px: int,
) -> ShadowFit:
    """Fit the sun's orthographic shadow projection.

    Across the sun's rays it spans the visible points (k, 3) (plus two texels) with the
    square that is smallest over rotations about the sun's axis (1° steps); along them it
    reaches from the sun-most corner of ``casters_box_rel`` (2, 3) (every part that can
    cast a shadow) to the farthest visible point.
    """
    f = -np.asarray(sun_direction_world, dtype=np.float64)
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    a, b = visible_rel @ r, visible_rel @ u
    phi = np.radians(np.arange(0.0, 90.0, 1.0))[:, None]
    rx = np.cos(phi) * a + np.sin(phi) * b
    ry = np.cos(phi) * b - np.sin(phi) * a
    side = np.maximum(np.ptp(rx, axis=1), np.ptp(ry, axis=1))
    best = float(phi[int(np.argmin(side)), 0])
    r, u = math.cos(best) * r + math.sin(best) * u, math.cos(best) * u - math.sin(best) * r
    lx, ly = visible_rel @ r, visible_rel @ u
    x0, x1, y0, y1 = lx.min(), lx.max(), ly.min(), ly.max()
    extent = max(x1 - x0, y1 - y0, 1e-3)
    pad = 2.0 * extent / size_px
    x0, x1, y0, y1 = x0 - pad, x1 + pad, y0 - pad, y1 + pad
    d0 = float(np.min(box_corners(casters_box_rel) @ f))
    d1 = float(np.max(visible_rel @ f))
    margin = 0.01 * (d1 - d0) + 0.1
    d0, d1 = d0 - margin, d1 + margin
    M = np.zeros((4, 4))
    M[0, :3] = 2.0 * r / (x1 - x0)
    M[0, 3] = -(x1 + x0) / (x1 - x0)
    M[1, :3] = 2.0 * u / (y1 - y0)
    M[1, 3] = -(y1 + y0) / (y1 - y0)
    M[2, :3] = 2.0 * f / (d1 - d0)
    M[2, 3] = -(d1 + d0) / (d1 - d0)
    M[3, 3] = 1.0
    texel = max(x1 - x0, y1 - y0) / size_px
    return ShadowFit(M, float(texel), float(d1 - d0))
