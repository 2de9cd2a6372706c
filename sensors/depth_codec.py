"""Depth images for the LiDAR: the seed's 8-bit packing and sampling at beam angles.

Steps 1-3 of the seed's LiDAR model (section 3.3.3; :mod:`sensors.lidar` runs them and
adds step 4, the noise): depth packed into 8-bit colour (Eq. 3.20-3.21) and unpacked
(Eq. 3.22) by :func:`encode_depth` / :func:`decode_depth`, and the virtual cameras around
a LiDAR with the resampling of their depth at the beams' angles (Eq. 3.23-3.26) by
:func:`depth_views` / :func:`sample_view`.

Packing
-------
The seed's LiDAR model gets depth out of Unreal as an ordinary 8-bit RGB image: a pixel
shader writes

    R = G = min((d/α)^γ, 1)                (Eq. 3.20, before the renderer's rounding)
    B     = ((d mod β) / β)^γ              (Eq. 3.21)

and the renderer stores each channel gamma-encoded, ``round(255 · c^(1/Γ))``, with its
"inverse gamma correction" Γ (:data:`RENDERER_GAMMA`). The shader's γ is there to cancel
Γ: with γ = Γ the stored values are linear in depth, R = round(255 d/α) and
B = round(255 frac(d/β)), so R holds the coarse digits of d over [0, α) in α/255 steps and
B the fine digits within each β in β/255 steps. :func:`encode_depth` returns that stored
image; :func:`decode_depth` undoes the renderer's gamma (``c = (q/255)^Γ``) and the
shader's (``c^(1/γ)``), then applies Eq. 3.22. With γ ≠ Γ both functions stay each
other's inverse, but the quantisation is no longer uniform in depth and the β/255 bound
is lost (the inconsistency the seed's γ removes; ``tests/sensors/test_depth_codec.py``).

Corrections to the printed equations, each needed for the round trip:

* Eq. 3.22 divides by 256; an 8-bit channel's largest value is 255, and with 256 the fine
  part of the decoded depth is off by up to β/256, which alone exceeds the β/510
  quantisation bound. Here: ``d' = [round(r·α/β − f) + f]·β`` with ``r`` and ``f`` the
  stored R and B mapped back to [0, 1] (÷ 255, then the two gammas undone). The round
  picks the integer part ⌊d/β⌋ correctly as long as R's quantisation (α/510 for γ = Γ)
  stays below β/2; :func:`check_codec` refuses parameters for which it would not.
* Eq. 3.20 saturates R at α but Eq. 3.21 keeps wrapping B, so a depth beyond α decodes
  to some wrapped value in [α − β/2, α + β/2). Here a depth at or beyond α — and any
  depth that is NaN, infinite or negative — is written as if it were α + β/4: R
  saturates and B takes a value that no depth below α produces with R = 255 (those lie
  within α/510 of α). :func:`decode_depth` returns NaN for every code that is not the
  encoding of a depth in [0, α): R ≠ G (Eq. 3.20 writes them equal), or a decoded depth
  outside the depths that R's code stands for, widened by B's quantisation. A decoded
  depth is kept below α (a code of a depth within β/510 under α would decode to α).
* Rounding is half-up (``floor(x + 0.5)``), as a UNORM conversion rounds.

Depth here is whatever the caller passes (the LiDAR passes planar depth, m along the
optical axis, as the rasterizer and Eq. 3.24 use it).

Sampling
--------
The beams are split into equal azimuth sectors, one virtual pinhole camera per sector at
the LiDAR's origin, looking along the sector's middle azimuth with image rows along
elevation (square pixels, ``px_per_deg`` at the image centre); each image is sized to
its beams plus a pixel of margin. A beam with unit direction (x, y, z) in a camera's
frame lands on image point (f·x/z + cx, f·y/z + cy) — Eq. 3.25-3.26 in camera terms —
and the range along it is Z/z for the depth Z there. Only the pixels the beams read go
through the packing: it works pixel by pixel, so this is bit for bit the same as packing
the whole image (a shader does it for free on a GPU). Sampling:

``nearest``: the nearest pixel, and, as the seed does, that pixel's back-projected point
(Eq. 3.24: Z·((u − cx)/f, (v − cy)/f, 1)): on the surface, but off the beam by up to
half a pixel. ``bilinear``: 1/Z interpolated between the four pixels around the image
point — exact on a plane, since 1/Z is affine in (u, v) over a planar facet — and the
point at Z/z along the exact beam; one missing neighbour is completed by the
parallelogram rule (exact for a plane up to its silhouette), with two or more missing
the nearest pixel's depth is used. In both, the nearest pixel decides whether the beam
returns and its label.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from sensors.camera import PinholeCamera

#: The renderer's inverse gamma correction (seed section 3.3.3: Unreal stores colour
#: gamma-encoded with γ = 2.2; a pure power law, as the seed models it, not piecewise sRGB).
RENDERER_GAMMA = 2.2

#: Eq. 3.20's α, m: the largest encodable depth (seed: α = 1000 cm).
DEFAULT_ALPHA_M = 10.0

#: Eq. 3.21's β, m: the period of the fine digits (seed: β = 100 cm).
DEFAULT_BETA_M = 1.0

#: The shader's gamma pre-compensation (seed: γ = 2.2, equal to the renderer's).
DEFAULT_GAMMA = 2.2

#: Largest 8-bit channel value.
_Q = 255.0

#: Where an invalid depth is written, in units of β beyond α (see the module docstring).
_INVALID_OFFSET_BETA = 0.25


def _exponent(gamma: float, renderer_gamma: float) -> float:
    """Exponent mapping a stored channel value (÷ 255) back to the linear digit: Γ/γ."""
    return renderer_gamma / gamma


def _to_unit(q: np.ndarray, p: float) -> np.ndarray:
    """Stored 8-bit value(s) → linear digit in [0, 1]: (q/255)^p (exactly q/255 for p = 1)."""
    x = np.asarray(q, dtype=np.float64) / _Q
    return x if p == 1.0 else x**p


def _bins(p: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The digits the encoder rounds to each stored code q = 0..255: (256,) float64 lower
    edge, upper edge, and the largest distance from the decoded digit (q/255)^p to an
    edge."""
    q = np.arange(256, dtype=np.float64)
    centre = (q / _Q) ** p
    lo = (np.maximum(q - 0.5, 0.0) / _Q) ** p
    hi = (np.minimum(q + 0.5, _Q) / _Q) ** p
    return lo, hi, np.maximum(centre - lo, hi - centre)


def check_codec(
    alpha_m: float, beta_m: float, gamma: float, renderer_gamma: float = RENDERER_GAMMA
) -> None:
    """Raise ValueError (naming the argument) unless the parameters make a codec that
    decodes every depth in [0, α) to within its quantisation and flags invalid codes."""
    for name, value in (
        ("alpha_m", alpha_m),
        ("beta_m", beta_m),
        ("gamma", gamma),
        ("renderer_gamma", renderer_gamma),
    ):
        try:
            ok = math.isfinite(float(value)) and float(value) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if not alpha_m > beta_m:
        raise ValueError(
            f"alpha_m must be larger than beta_m (Eq. 3.20-3.21: α > β), got alpha_m="
            f"{alpha_m!r} and beta_m={beta_m!r}"
        )
    _, _, half = _bins(_exponent(gamma, renderer_gamma))
    coarse_m = alpha_m * float(half.max())
    fine_m = beta_m * float(half.max())
    if coarse_m + fine_m >= 0.5 * beta_m:
        raise ValueError(
            f"alpha_m / beta_m = {alpha_m / beta_m:g} is too large for gamma={gamma!r}: R's "
            f"quantisation ({coarse_m:.4g} m) plus B's ({fine_m:.4g} m) must stay below "
            f"beta_m / 2 for Eq. 3.22 to recover the integer part; lower alpha_m or raise beta_m"
        )
    if 2.0 * fine_m >= _INVALID_OFFSET_BETA * beta_m:
        raise ValueError(
            f"gamma={gamma!r} against renderer_gamma={renderer_gamma!r} quantises B so coarsely "
            f"({fine_m / beta_m:.3g} of beta_m) that the invalid code could not be told apart"
        )


def encode_depth(
    depth_m: np.ndarray,
    alpha_m: float = DEFAULT_ALPHA_M,
    beta_m: float = DEFAULT_BETA_M,
    gamma: float = DEFAULT_GAMMA,
    *,
    renderer_gamma: float = RENDERER_GAMMA,
) -> np.ndarray:
    """The 8-bit image a renderer stores for the seed's depth shader (Eq. 3.20-3.21).

    Parameters
    ----------
    depth_m:
        (...) float depth, m (any shape, e.g. (H, W)). Valid in [0, alpha_m); NaN,
        infinite, negative and >= alpha_m are written as the invalid code.
    alpha_m, beta_m:
        Eq. 3.20-3.21's α (range) and β (fine period), m, α > β.
    gamma:
        The shader's gamma pre-compensation γ (Eq. 3.20-3.21).
    renderer_gamma:
        The renderer's inverse gamma Γ, applied on storing (c → c^(1/Γ)).

    Returns
    -------
    (..., 3) uint8 R, G, B with R = G.

    With γ = Γ the two power laws cancel and are skipped (the stored value is then
    ``round(255 d/α)``, bit for bit what the composition gives up to float rounding).
    """
    check_codec(alpha_m, beta_m, gamma, renderer_gamma)
    d = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d >= 0.0) & (d < alpha_m)
    d = np.where(valid, d, alpha_m + _INVALID_OFFSET_BETA * beta_m)
    ratio = d / beta_m
    digits_rg = np.minimum(d / alpha_m, 1.0)  # Eq. 3.20 (the min saturates at α)
    digits_b = ratio - np.floor(ratio)  # Eq. 3.21: (d mod β) / β
    p = _exponent(gamma, renderer_gamma)
    if p != 1.0:
        # Shader writes digits^γ; the renderer stores (digits^γ)^(1/Γ) = digits^(1/p).
        digits_rg = (digits_rg**gamma) ** (1.0 / renderer_gamma)
        digits_b = (digits_b**gamma) ** (1.0 / renderer_gamma)
    image = np.empty((*d.shape, 3), dtype=np.uint8)
    rg = np.floor(_Q * digits_rg + 0.5).astype(np.uint8)
    image[..., 0] = rg
    image[..., 1] = rg
    image[..., 2] = np.floor(_Q * np.minimum(digits_b, 1.0) + 0.5).astype(np.uint8)
    return image


def decode_depth(
    image: np.ndarray,
    alpha_m: float = DEFAULT_ALPHA_M,
    beta_m: float = DEFAULT_BETA_M,
    gamma: float = DEFAULT_GAMMA,
    *,
    renderer_gamma: float = RENDERER_GAMMA,
) -> np.ndarray:
    """Depth from an image written by :func:`encode_depth` (Eq. 3.22, corrected).

    Parameters
    ----------
    image:
        (..., 3) uint8 R, G, B (e.g. (H, W, 3)).
    alpha_m, beta_m, gamma, renderer_gamma:
        As given to :func:`encode_depth`.

    Returns
    -------
    (...) float32 depth in [0, alpha_m), m; NaN where the code is not the encoding of a
    depth in [0, alpha_m) (the encoder's invalid code, R ≠ G, or R and B inconsistent).
    For a depth d in [0, α) and γ = Γ the decoded value is within β/510 (+ float32
    rounding) of d.
    """
    check_codec(alpha_m, beta_m, gamma, renderer_gamma)
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim < 1 or img.shape[-1] != 3:
        raise ValueError(
            f"image must be a (..., 3) uint8 RGB array, got shape {img.shape} dtype {img.dtype}"
        )
    p = _exponent(gamma, renderer_gamma)
    r_code = img[..., 0]
    b_code = img[..., 2]
    coarse = _to_unit(r_code, p)  # ≈ d / α
    fine = _to_unit(b_code, p)  # ≈ (d mod β) / β
    # Eq. 3.22 with 255 for the printed 256: integer part from R, fraction from B.
    whole = np.floor(coarse * (alpha_m / beta_m) - fine + 0.5)
    depth = (whole + fine) * beta_m
    lo, hi, half = _bins(p)
    slack = beta_m * half[b_code] + 1e-9 * alpha_m
    low_m = alpha_m * lo[r_code] - slack
    high_m = alpha_m * hi[r_code] + slack
    bad = (r_code != img[..., 1]) | (depth < low_m) | (depth > high_m)
    # Codes of depths just below α can decode to α itself: keep them below it.
    below_alpha = np.nextafter(np.float32(alpha_m), np.float32(0.0))
    return np.where(bad, np.nan, np.minimum(depth, below_alpha)).astype(np.float32)


# -- sampling at the beams' angles ---------------------------------------------------------


#: Widest azimuth sector one virtual camera covers, deg (chosen: for a ±45° beam fan, four
#: 90° cameras render 22.6 f² px against 41.6 f² for three 120° ones, f the focal length,
#: so the fewest cameras are the fewest of at most 90°).
MAX_SECTOR_DEG = 90.0

#: Widest sector a pinhole camera is asked to cover, deg.
MAX_CAMERA_SECTOR_DEG = 150.0

#: Largest |elevation| cameras around the horizon sample, deg.
MAX_ELEVATION_DEG = 80.0

#: Largest virtual image side, px (the rasterizer's framebuffers).
MAX_IMAGE_PX = 8192


@dataclass(frozen=True)
class DepthImageOptions:
    """Knobs of the LiDAR's ``"depth_images"`` method.

    ``encoding``: ``"8bit"`` (Eq. 3.20-3.22 with ``alpha_m``, ``beta_m``, ``gamma``; depths
    at or beyond ``alpha_m`` are lost) or ``"float"`` (the rasterizer's float32 depth).
    ``px_per_deg``: pixel density of the virtual cameras at their image centre, px/deg
    (finer toward the edges). ``sampling``: ``"nearest"`` or ``"bilinear"`` (module
    docstring). ``cameras``: number of virtual cameras, None for the fewest whose sectors
    are at most :data:`MAX_SECTOR_DEG` wide.
    """

    encoding: Literal["8bit", "float"] = "8bit"
    px_per_deg: float = 4.0
    sampling: Literal["nearest", "bilinear"] = "nearest"
    cameras: int | None = None
    alpha_m: float = DEFAULT_ALPHA_M
    beta_m: float = DEFAULT_BETA_M
    gamma: float = DEFAULT_GAMMA

    def __post_init__(self) -> None:
        if self.encoding not in ("8bit", "float"):
            raise ValueError(f"encoding must be '8bit' or 'float', got {self.encoding!r}")
        if self.sampling not in ("nearest", "bilinear"):
            raise ValueError(f"sampling must be 'nearest' or 'bilinear', got {self.sampling!r}")
        ppd = self.px_per_deg
        if not (isinstance(ppd, int | float) and math.isfinite(ppd) and 0 < ppd <= 1000):
            raise ValueError(f"px_per_deg must be in (0, 1000] px/deg, got {ppd!r}")
        if self.cameras is not None and (
            int(self.cameras) != self.cameras or not 1 <= self.cameras <= 64
        ):
            raise ValueError(
                f"cameras must be None or a whole number in [1, 64], got {self.cameras!r}"
            )
        if self.encoding == "8bit":
            check_codec(self.alpha_m, self.beta_m, self.gamma)

    @property
    def codec(self) -> tuple[float, float, float] | None:
        """(alpha_m, beta_m, gamma) of the 8-bit packing, None for float depth."""
        return None if self.encoding == "float" else (self.alpha_m, self.beta_m, self.gamma)


@dataclass(frozen=True, eq=False)
class DepthView:
    """One virtual camera around a LiDAR and the beams it samples.

    Attributes
    ----------
    R_lidar_cam:
        (3, 3) float64 the camera's optical axes (x right, y down, z forward) as columns
        in the LiDAR frame.
    f, cx, cy, width, height:
        Square-pixel intrinsics, px, and image size, px.
    beams:
        (m,) int64 indices of the beams it samples (into the LiDAR's flat beam order).
    u, v:
        (m,) float64 image point of each beam, px (pixel centres at integers).
    cos_axis:
        (m,) float64 camera-frame z of each unit beam direction (range = depth / cos_axis).
    nearest:
        (m,) int64 flat index (v·width + u) of each beam's nearest pixel.
    pixel_ray:
        (m, 3) float64 ray through that pixel's centre, camera z = 1, LiDAR frame (so the
        pixel's back-projected point is depth · pixel_ray).
    """

    R_lidar_cam: np.ndarray
    f: float
    cx: float
    cy: float
    width: int
    height: int
    beams: np.ndarray
    u: np.ndarray
    v: np.ndarray
    cos_axis: np.ndarray
    nearest: np.ndarray
    pixel_ray: np.ndarray

    def camera(self, T_world_lidar: np.ndarray) -> PinholeCamera:
        """The camera posed for a LiDAR at ``T_world_lidar`` (4, 4), LiDAR frame → world."""
        T = np.eye(4)
        T[:3, :3] = self.R_lidar_cam
        return PinholeCamera(
            self.f, self.f, self.cx, self.cy, self.width, self.height, T_world_lidar @ T
        )


def depth_views(
    directions: np.ndarray,
    azimuth_rad: np.ndarray,
    hfov_deg: float,
    options: DepthImageOptions,
) -> list[DepthView]:
    """The virtual cameras that cover a beam pattern: equal azimuth sectors over
    ``hfov_deg`` (centred on the LiDAR's +x), one camera each.

    directions: (n, 3) float unit beam directions, LiDAR frame. azimuth_rad: (n,) float
    their azimuths in [−hfov/2, hfov/2], rad. Raises ValueError for beams steeper than
    :data:`MAX_ELEVATION_DEG` or images larger than :data:`MAX_IMAGE_PX`.
    """
    d = np.asarray(directions, dtype=np.float64)
    steepest = math.degrees(math.asin(min(1.0, float(np.max(np.abs(d[:, 2]))))))
    if steepest > MAX_ELEVATION_DEG:
        raise ValueError(
            f"method 'depth_images' samples elevations within ±{MAX_ELEVATION_DEG:g} deg, got "
            f"a beam at {steepest:.1f} deg; use method='raycast'"
        )
    n_cam = options.cameras or math.ceil(hfov_deg / MAX_SECTOR_DEG - 1e-9)
    sector = math.radians(hfov_deg) / n_cam
    if sector >= math.radians(MAX_CAMERA_SECTOR_DEG):
        raise ValueError(
            f"cameras={n_cam} leaves {math.degrees(sector):.0f} deg per camera, more than a "
            f"pinhole camera covers ({MAX_CAMERA_SECTOR_DEG:g} deg): use more cameras"
        )
    lo = -0.5 * math.radians(hfov_deg)
    sector_of = np.clip(np.floor((azimuth_rad - lo) / sector).astype(np.int64), 0, n_cam - 1)
    f = options.px_per_deg * 180.0 / math.pi
    views = []
    for j in range(n_cam):
        beams = np.flatnonzero(sector_of == j)
        if len(beams) == 0:
            continue
        yaw = lo + (j + 0.5) * sector
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])
        d_cam = d[beams] @ R
        x, y = d_cam[:, 0] / d_cam[:, 2], d_cam[:, 1] / d_cam[:, 2]
        top, bottom = max(-float(y.min()), 0.0), max(float(y.max()), 0.0)
        # One pixel of margin on every side, so the four pixels around a beam exist.
        width = math.ceil(2.0 * f * float(np.max(np.abs(x)))) + 3
        height = math.ceil(f * (top + bottom)) + 3
        if max(width, height) > MAX_IMAGE_PX:
            raise ValueError(
                f"px_per_deg={options.px_per_deg!r} needs a {width} x {height} px virtual image "
                f"(at most {MAX_IMAGE_PX} px a side); lower px_per_deg or use more cameras"
            )
        cx, cy = 0.5 * (width - 1), f * top + 1.0
        u, v = f * x + cx, f * y + cy
        ui, vi = np.floor(u + 0.5), np.floor(v + 0.5)
        ray_cam = np.stack([(ui - cx) / f, (vi - cy) / f, np.ones_like(ui)], axis=1)
        views.append(
            DepthView(
                R_lidar_cam=R,
                f=f,
                cx=cx,
                cy=cy,
                width=width,
                height=height,
                beams=beams,
                u=u,
                v=v,
                cos_axis=d_cam[:, 2].copy(),
                nearest=(vi * width + ui).astype(np.int64),
                pixel_ray=ray_cam @ R.T,
            )
        )
    return views


def sample_view(
    view: DepthView, depth: np.ndarray, options: DepthImageOptions
) -> tuple[np.ndarray, np.ndarray | None]:
    """Ranges of ``view``'s beams from its depth image (steps 1-3).

    depth: (height, width) float32 planar depth, m, NaN where nothing was hit (the
    rasterizer's ``"depth"``). Returns range (m,) float64 m, NaN where the beam does not
    return (nothing hit, or an invalid 8-bit code), and for ``"nearest"`` the unit
    directions (m, 3) of the returned points (the pixels' rays, LiDAR frame), for
    ``"bilinear"`` None (the points lie on the beams).
    """
    flat = np.asarray(depth).reshape(-1)
    if flat.size != view.width * view.height:
        raise ValueError(
            f"depth must be a ({view.height}, {view.width}) image, got shape {np.shape(depth)}"
        )
    z_near = _read_depth(flat, view.nearest, options.codec)
    if options.sampling == "nearest":
        length = np.linalg.norm(view.pixel_ray, axis=1)
        return z_near * length, view.pixel_ray / length[:, None]
    return _bilinear_depth(view, flat, z_near, options.codec) / view.cos_axis, None


def _read_depth(
    depth: np.ndarray, index: np.ndarray, codec: tuple[float, float, float] | None
) -> np.ndarray:
    """(m,) float64 depth at flat pixel ``index``, m, through the 8-bit codec when given
    (NaN where nothing was hit or the code is invalid)."""
    z = depth[index].astype(np.float64)
    if codec is None:
        return z
    alpha, beta, gamma = codec
    return decode_depth(encode_depth(z, alpha, beta, gamma), alpha, beta, gamma).astype(np.float64)


def _bilinear_depth(
    view: DepthView,
    depth: np.ndarray,
    z_near: np.ndarray,
    codec: tuple[float, float, float] | None,
) -> np.ndarray:
    """(m,) float64 depth at each beam's image point by bilinear interpolation of 1/Z over
    the four pixels around it (NaN where the nearest pixel has no depth).

    Where one of the four has no depth, its 1/Z is completed by the parallelogram rule
    (an affine function has w00 + w11 = w10 + w01), which keeps a plane exact up to its
    silhouette; where two or more have none, the nearest pixel's depth is used."""
    u0, v0 = np.floor(view.u), np.floor(view.v)
    fu, fv = view.u - u0, view.v - v0
    base = (v0 * view.width + u0).astype(np.int64)
    corners = np.stack([base, base + 1, base + view.width, base + view.width + 1])
    z = _read_depth(depth, corners.reshape(-1), codec).reshape(4, -1)
    has = np.isfinite(z) & (z > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(has, 1.0 / z, 0.0)
    sign = np.array([1.0, -1.0, -1.0, 1.0])[:, None]
    one_missing = np.sum(~has, axis=0) == 1
    completed = -sign * np.sum(sign * w, axis=0)  # the value the missing corner needs
    w = np.where(~has & one_missing, completed, w)
    weights = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv])
    inverse = np.sum(weights * w, axis=0)
    ok = (np.all(has, axis=0) | one_missing) & np.all(w > 0, axis=0) & np.isfinite(z_near)
    with np.errstate(divide="ignore"):
        return np.where(ok, 1.0 / np.where(ok, inverse, 1.0), z_near)
