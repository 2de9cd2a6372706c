"""Raindrops on the lens (seed section 3.3.2, Fig. 3.29b): drops that refract a locally
flipped, blurred image of the scene and slide down between frames.

Thin-lens approximation: a drop on the lens is a small plano-convex water lens of short
focal length. It forms a real, inverted image of the scene just behind itself, which the
camera — focused far beyond — sees as an inverted, minified and defocused copy of the
scene around the drop. So inside a drop of centre c and radius r, the pixel p shows the
scene at c − s · (p − c) (a point reflection through c, scaled by ``REFRACTION_SCALE``),
blurred by a Gaussian of ``blur_px``, and a little darker towards the rim, where light
leaves the drop at grazing angles. Pixels outside every drop are untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from scenes.imaging import RainSpec
from sensors.exposure import check_radiance

#: A drop shows the scene within this many drop radii of its centre (chosen: the minified
#: view through a drop covers a few times its own size in the seed's Fig. 3.29b).
REFRACTION_SCALE = 2.5

#: The rim darkens from this fraction of the radius outward (chosen).
RIM_START = 0.7

#: Share of light lost at the very rim of a drop (chosen: "slightly darker").
RIM_DARKENING = 0.3

#: Gaussian blur support, standard deviations each side (scipy's default truncate).
_BLUR_TRUNCATE = 4.0


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sample (h, w, 3) ``image`` at float pixel coordinates (clamped to the image):
    (n, 3), a convex combination of the four neighbours."""
    h, w = image.shape[:2]
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0).astype(np.float32)[:, None]
    fy = (y - y0).astype(np.float32)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _rim_factor(rel: np.ndarray) -> np.ndarray:
    """Transmission at relative radius ``rel`` = |p − c| / r in [0, 1): 1 inside
    ``RIM_START``, falling smoothly to 1 − ``RIM_DARKENING`` at the rim."""
    u = np.clip((rel - RIM_START) / (1.0 - RIM_START), 0.0, 1.0)
    return (1.0 - RIM_DARKENING * u * u * (3.0 - 2.0 * u)).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Raindrops:
    """The drops on one camera's lens at one instant.

    Attributes
    ----------
    shape:
        (H, W) of the image, px.
    centers_px:
        (N, 2) float64 drop centres (x right, y down), px; pixel centres at integers.
    radii_px:
        (N,) float64 drop radii, px (> 0).
    spec:
        The scenario's rain parameters (blur, sliding speed, and the size distribution new
        drops are drawn from).
    """

    shape: tuple[int, int]
    centers_px: np.ndarray
    radii_px: np.ndarray
    spec: RainSpec

    def __post_init__(self) -> None:
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"shape must be (H, W) with H, W >= 1, got {self.shape!r}")
        centers = np.array(self.centers_px, dtype=np.float64).reshape(-1, 2)
        radii = np.array(self.radii_px, dtype=np.float64).reshape(-1)
        if radii.shape != (centers.shape[0],):
            raise ValueError(f"radii_px must have shape ({centers.shape[0]},), got {radii.shape}")
        if not np.all(np.isfinite(centers)):
            raise ValueError("centers_px must be finite")
        if not np.all(np.isfinite(radii) & (radii > 0.0)):
            raise ValueError("radii_px must be finite and > 0")
        centers.setflags(write=False)
        radii.setflags(write=False)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "centers_px", centers)
        object.__setattr__(self, "radii_px", radii)

    @staticmethod
    def _draw_radii(spec: RainSpec, n: int, rng: np.random.Generator) -> np.ndarray:
        """Log-normal radii, median ``spec.radius_px``, log-spread ``spec.radius_spread``."""
        return spec.radius_px * np.exp(spec.radius_spread * rng.standard_normal(n))

    @classmethod
    def sample(cls, spec: RainSpec, shape: tuple[int, int], rng: np.random.Generator) -> Raindrops:
        """``spec.count`` drops with centres uniform over the image."""
        height, width = (int(s) for s in shape)
        n = int(spec.count)
        x = rng.random(n) * width - 0.5
        y = rng.random(n) * height - 0.5
        return cls((height, width), np.column_stack((x, y)), cls._draw_radii(spec, n, rng), spec)

    def advance(self, dt_s: float, rng: np.random.Generator) -> Raindrops:
        """The drops ``dt_s`` seconds later: every drop slides down by speed_px_s · dt_s; a
        drop that has left the bottom edge is replaced by a new one (new radius, random x)
        just above the top edge. Returns a new :class:`Raindrops`; ``rng`` is drawn from
        only for replaced drops."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be a finite time >= 0 in s, got {dt_s!r}")
        height, width = self.shape
        centers = self.centers_px.copy()
        radii = self.radii_px.copy()
        centers[:, 1] += self.spec.speed_px_s * dt_s
        gone = np.flatnonzero(centers[:, 1] - radii > height - 0.5)
        if gone.size:
            radii[gone] = self._draw_radii(self.spec, gone.size, rng)
            centers[gone, 0] = rng.random(gone.size) * width - 0.5
            centers[gone, 1] = -0.5 - radii[gone]
        return Raindrops(self.shape, centers, radii, self.spec)

    @staticmethod
    def _blur(image: np.ndarray, box: tuple[int, int, int, int], sigma: float) -> np.ndarray:
        """``image[y0:y1, x0:x1]`` (box = (x0, x1, y0, y1)) blurred by a Gaussian of
        ``sigma`` px, edge pixels repeated."""
        x0, x1, y0, y1 = box
        crop = image[y0:y1, x0:x1]
        if sigma <= 0.0:
            return crop
        return gaussian_filter(
            crop, sigma=(sigma, sigma, 0.0), mode="nearest", truncate=_BLUR_TRUNCATE
        )

    def apply(self, radiance: np.ndarray) -> np.ndarray:
        """The scene seen through the drops.

        ``radiance``: (H, W, 3) float linear radiance. Returns (H, W, 3) float32: a copy in
        which every pixel inside a drop shows the point-reflected, blurred scene around
        it (module docstring) and every other pixel is bit-for-bit the input. Where drops
        overlap, the later one in ``centers_px`` is in front. The output never exceeds the
        input's maximum, and is at least (1 − RIM_DARKENING) times its minimum.
        """
        arr = check_radiance(radiance)
        height, width = self.shape
        if arr.shape != (height, width, 3):
            raise ValueError(f"radiance must have shape {(height, width, 3)}, got {arr.shape}")
        out = arr.copy()
        if self.centers_px.shape[0] == 0:
            return out
        cx, cy = self.centers_px[:, 0], self.centers_px[:, 1]
        r = self.radii_px
        visible = (
            (cx + r > -0.5) & (cx - r < width - 0.5) & (cy + r > -0.5) & (cy - r < height - 0.5)
        )
        if not visible.any():
            return out
        source = arr
        top = np.float32(arr.max())
        if not math.isfinite(top):  # keep inf × 0 out of the blur and interpolation weights
            source = np.minimum(arr, np.float32(np.finfo(np.float32).max / 16))
        sigma = float(self.spec.blur_px)
        margin = math.ceil(_BLUR_TRUNCATE * sigma) + 1
        idx = np.flatnonzero(visible)
        # A drop samples the scene within REFRACTION_SCALE · r of its centre; blurring just
        # that box (plus the filter's support, edge pixels repeated at the image border)
        # gives the same values as blurring the whole image. Blur one box around all drops,
        # or one per drop, whichever is fewer pixels.
        reach = REFRACTION_SCALE * r[idx] + margin
        lo_x = np.maximum(0, np.floor(cx[idx] - reach)).astype(np.int64)
        hi_x = np.minimum(width, np.ceil(cx[idx] + reach) + 1).astype(np.int64)
        lo_y = np.maximum(0, np.floor(cy[idx] - reach)).astype(np.int64)
        hi_y = np.minimum(height, np.ceil(cy[idx] + reach) + 1).astype(np.int64)
        union = (int(lo_x.min()), int(hi_x.max()), int(lo_y.min()), int(hi_y.max()))
        per_drop_px = int(np.sum((hi_x - lo_x) * (hi_y - lo_y)))
        shared = None
        if per_drop_px >= (union[1] - union[0]) * (union[3] - union[2]):
            shared = (union, self._blur(source, union, sigma))
        for k, i in enumerate(idx):
            c_x, c_y, rad = float(cx[i]), float(cy[i]), float(r[i])
            x0, x1 = max(0, math.ceil(c_x - rad)), min(width - 1, math.floor(c_x + rad))
            y0, y1 = max(0, math.ceil(c_y - rad)), min(height - 1, math.floor(c_y + rad))
            if x0 > x1 or y0 > y1:
                continue
            yy, xx = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
            dx, dy = xx - c_x, yy - c_y
            rel = np.hypot(dx, dy) / rad
            inside = rel < 1.0
            if not inside.any():
                continue
            if shared is None:
                box = (int(lo_x[k]), int(hi_x[k]), int(lo_y[k]), int(hi_y[k]))
                crop = self._blur(source, box, sigma)
            else:
                box, crop = shared
            # Source points outside the image take the nearest edge pixel.
            src_x = np.clip(c_x - REFRACTION_SCALE * dx[inside], 0.0, width - 1.0) - box[0]
            src_y = np.clip(c_y - REFRACTION_SCALE * dy[inside], 0.0, height - 1.0) - box[2]
            value = _bilinear(crop, src_x, src_y) * _rim_factor(rel[inside])[:, None]
            out[yy[inside], xx[inside]] = np.minimum(value, top)
        return out
