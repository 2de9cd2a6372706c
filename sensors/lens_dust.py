"""Dust stuck to the lens (seed section 3.3.2, after Gu, Ramamoorthi, Belhumeur and Nayar,
"Removing image artifacts due to dirty camera lenses and thin occluders", SIGGRAPH Asia
2009).

The dust sits on the lens plane, out of focus. The light reaching one pixel crosses that
plane through the aperture's projection, a disk of radius a; the share of it the dust
blocks is the dust's opacity averaged over that disk. So the attenuation map is the
particle opacity mask convolved with the normalised aperture disk,
A = clip(α ∗ k, 0, 1), and the image is I = I₀ · (1 − A) + scatter · A · E_sun — the
second term is the sunlight the dust scatters into the camera (the reference's b ∗ k with
b proportional to the dust's opacity, an assumption: the exact form is unverified).

The three regimes of section 3.3.2 follow for a particle of radius R:

- R ≫ a (large): A = α over a disk of radius R − a (full occlusion when α = 1), fading to
  0 over a soft edge 2a wide;
- R ≈ a (medium): no full occlusion; A peaks at the centre at α (R/a)² over a small top of
  radius a − R and fades over 2R;
- R ≪ a (small): a plateau of α (R/a)² over a disk of radius a − R with a short edge.

Lens plane to image: the lens's ``lens_diameter_mm`` spans the image diagonal, so one
millimetre on the lens is hypot(H, W) / lens_diameter_mm pixels (chosen: the image is the
lens's inscribed rectangle). Particles are placed uniformly over that lens disk.

Dirt that accumulates (``rising_dust.lens_dirt_per_dose``, :mod:`scenes.plume`): a lens
that has taken a dust dose D (particles·s/m³, :func:`camera_dust_dose`: the plume's
density integrated along the camera's path) carries ``spec.count`` +
round(lens_dirt_per_dose · D) particles (:func:`lens_particle_count`, the dirt capped at
:data:`MAX_LENS_DIRT_PARTICLES`). The dirt is the same dust as ``spec`` describes (size,
spread, opacity). Its particles are the first ones of a fixed sequence drawn from a seeded
generator (:func:`lens_dirt_seed`, :func:`dirt_particles`), so a larger dose keeps every
particle of a smaller one and adds more: dirt only accumulates. Its attenuation is kept
up to date as particles land (:class:`DirtLayer`, :class:`GatheringLens`) instead of
recomputed, with the same bytes however the particles arrived.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import fftconvolve

from scenes.imaging import LensDustSpec
from sensors.dirt_kernel import OPACITY_UNITS, add_particles, rescatter
from sensors.exposure import check_radiance

if TYPE_CHECKING:
    from scenes.world import WorldState

#: Largest single-particle opacity kept when transmissions multiply, so log(1 − α) stays
#: finite; a fully opaque particle then transmits 1e-7 (chosen, below float32 resolution).
_MAX_OPACITY = 1.0 - 1e-7

#: Attenuation below this is set to exactly 0: FFT round-off (~1e-16) otherwise touches
#: every pixel (chosen, far below one 16-bit step).
_ATTENUATION_FLOOR = 1e-7

#: Particles are rasterised in batches of at most this many pixel samples (memory bound).
_BATCH_SAMPLES = 4_000_000

#: Most dirt particles a lens gathers from the rising dust (chosen: as many as a
#: ``LensDustSpec`` may hold; far past the dose that covers a lens).
MAX_LENS_DIRT_PARTICLES = 1_000_000
#: Dirt particles drawn from one child of a lens's dirt seed (chosen: a block costs a few
#: tens of microseconds to draw, and a lens draws at most one block it does not use).
DIRT_BLOCK_PARTICLES = 4096
#: Spawn key of the lens dirt's seeded draws (distinct from every frame's
#: ``SeedSequence([seed, frame])``, which has no spawn key, and from the field's keys).
_LENS_DIRT_KEY = 4


def px_per_mm(shape: tuple[int, int], lens_diameter_mm: float) -> float:
    """Image pixels per millimetre on the lens plane: the lens diameter spans the diagonal."""
    height, width = shape
    return math.hypot(height, width) / float(lens_diameter_mm)


def disk_kernel(radius_px: float) -> np.ndarray:
    """(2n + 1, 2n + 1) float64 anti-aliased disk of radius ``radius_px``, summing to 1.

    Coverage per pixel is the linear ramp clip(r + 0.5 − d, 0, 1) (d: distance of the
    pixel centre); a radius under half a pixel gives the single-pixel identity kernel.
    """
    k = disk_coverage(radius_px)
    return k / k.sum()


def disk_coverage(radius_px: float) -> np.ndarray:
    """(2n + 1, 2n + 1) float64 coverage clip(r + 0.5 − d, 0, 1) of the disk of radius
    ``radius_px`` (n = ceil(r + 0.5)): :func:`disk_kernel` before it is normalised."""
    if not (math.isfinite(radius_px) and radius_px >= 0.0):
        raise ValueError(f"radius_px must be finite and >= 0, got {radius_px!r}")
    n = math.ceil(radius_px + 0.5)
    y, x = np.mgrid[-n : n + 1, -n : n + 1]
    return np.clip(radius_px + 0.5 - np.hypot(x, y), 0.0, 1.0)


def _rasterise_log_transmission(
    canvas_shape: tuple[int, int],
    centers_xy: np.ndarray,
    radii: np.ndarray,
    opacity: np.ndarray,
) -> np.ndarray:
    """Sum over particles of log(1 − α · coverage) on a canvas, (h, w) float64.

    Particles of radius ≥ 1 px get ramp coverage clip(R + 0.5 − d, 0, 1) (area
    π (R² + 1/12)); smaller ones splat their area π R² bilinearly onto four pixels.
    """
    h, w = canvas_shape
    total = np.zeros(h * w, dtype=np.float64)

    def accumulate(iy: np.ndarray, ix: np.ndarray, alpha_cov: np.ndarray) -> None:
        keep = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w) & (alpha_cov > 0.0)
        val = np.log1p(-np.minimum(alpha_cov[keep], _MAX_OPACITY))
        total[:] += np.bincount(iy[keep] * w + ix[keep], weights=val, minlength=h * w)

    small = radii < 1.0
    if small.any():
        cx, cy = centers_xy[small, 0], centers_xy[small, 1]
        area_alpha = opacity[small] * math.pi * radii[small] ** 2
        x0, y0 = np.floor(cx).astype(np.int64), np.floor(cy).astype(np.int64)
        fx, fy = cx - x0, cy - y0
        for dy, dx, wgt in (
            (0, 0, (1 - fx) * (1 - fy)),
            (0, 1, fx * (1 - fy)),
            (1, 0, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            accumulate(y0 + dy, x0 + dx, area_alpha * wgt)
    big = ~small
    half = np.ceil(radii[big] + 0.5).astype(np.int64)
    cxy, rad, alp = centers_xy[big], radii[big], opacity[big]
    for n in np.unique(half):
        group = np.flatnonzero(half == n)
        side = 2 * int(n) + 1
        offs = np.arange(-n, n + 1)
        per_batch = max(1, _BATCH_SAMPLES // (side * side))
        for start in range(0, group.size, per_batch):
            sel = group[start : start + per_batch]
            px0 = np.rint(cxy[sel, 0]).astype(np.int64)
            py0 = np.rint(cxy[sel, 1]).astype(np.int64)
            ix = px0[:, None, None] + offs[None, None, :]
            iy = py0[:, None, None] + offs[None, :, None]
            d = np.hypot(ix - cxy[sel, 0, None, None], iy - cxy[sel, 1, None, None])
            cov = np.clip(rad[sel, None, None] + 0.5 - d, 0.0, 1.0)
            ix_b, iy_b = np.broadcast_arrays(ix, iy)
            accumulate(iy_b.ravel(), ix_b.ravel(), (alp[sel, None, None] * cov).ravel())
    return total.reshape(h, w)


def _finished(attenuation: np.ndarray) -> np.ndarray:
    """(H, W) float32 read-only attenuation in [0, 1] of a float64 one: FFT round-off under
    :data:`_ATTENUATION_FLOOR` set to 0, then clipped."""
    att = np.array(attenuation, dtype=np.float64)
    att[att < _ATTENUATION_FLOOR] = 0.0
    out = np.clip(att, 0.0, 1.0).astype(np.float32)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class LensDust:
    """Dust particles on one camera's lens, in image pixel coordinates.

    Attributes
    ----------
    shape:
        (H, W) of the image, px.
    centers_px:
        (N, 2) float64 particle centres (x right, y down), px; pixel centres at integers.
        Particles may lie outside the image: their blur can still reach it.
    radii_px:
        (N,) float64 particle radii projected to the image, px.
    opacity:
        (N,) float64 particle opacity in [0, 1].
    aperture_radius_px:
        Radius a of the aperture's projection on the lens plane, px.
    scatter:
        Share of the direct sunlight on the lens that opaque dust scatters into the image.
    dirt:
        How many of the particles, the last ones, are dirt gathered from the rising dust
        (:func:`dirty_lens`); their attenuation is added by a :class:`DirtLayer`, which can
        be extended particle by particle. 0: none.
    """

    shape: tuple[int, int]
    centers_px: np.ndarray
    radii_px: np.ndarray
    opacity: np.ndarray
    aperture_radius_px: float
    scatter: float = 0.0
    dirt: int = 0

    def __post_init__(self) -> None:
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"shape must be (H, W) with H, W >= 1, got {self.shape!r}")
        centers = np.asarray(self.centers_px, dtype=np.float64).reshape(-1, 2)
        n = centers.shape[0]
        radii = np.asarray(self.radii_px, dtype=np.float64).reshape(-1)
        opacity = np.broadcast_to(np.asarray(self.opacity, dtype=np.float64), (n,)).copy()
        if radii.shape != (n,):
            raise ValueError(f"radii_px must have shape ({n},), got {radii.shape}")
        if not np.all(np.isfinite(centers)):
            raise ValueError("centers_px must be finite")
        if not np.all(np.isfinite(radii) & (radii >= 0.0)):
            raise ValueError("radii_px must be finite and >= 0")
        if not np.all((opacity >= 0.0) & (opacity <= 1.0)):
            raise ValueError("opacity must lie in [0, 1]")
        a = float(self.aperture_radius_px)
        if not (math.isfinite(a) and a >= 0.0):
            raise ValueError(f"aperture_radius_px must be finite and >= 0, got {a!r}")
        if not (math.isfinite(self.scatter) and self.scatter >= 0.0):
            raise ValueError(f"scatter must be finite and >= 0, got {self.scatter!r}")
        for arr in (centers, radii, opacity):
            arr.setflags(write=False)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "centers_px", centers)
        object.__setattr__(self, "radii_px", radii)
        object.__setattr__(self, "opacity", opacity)
        object.__setattr__(self, "aperture_radius_px", a)
        if not (isinstance(self.dirt, int | np.integer) and 0 <= self.dirt <= n):
            raise ValueError(
                f"dirt must be a whole number of particles in [0, {n}], got {self.dirt!r}"
            )
        object.__setattr__(self, "dirt", int(self.dirt))

    @classmethod
    def sample(
        cls, spec: LensDustSpec, shape: tuple[int, int], rng: np.random.Generator
    ) -> LensDust:
        """``spec.count`` particles placed uniformly over the lens disk (diameter: the image
        diagonal), diameters log-normal with median ``spec.size_mm`` and log-spread
        ``spec.size_spread``, all of opacity ``spec.opacity``."""
        height, width = (int(s) for s in shape)
        scale = px_per_mm((height, width), spec.lens_diameter_mm)
        n = int(spec.count)
        lens_radius = 0.5 * math.hypot(height, width)
        r = lens_radius * np.sqrt(rng.random(n))
        phi = rng.random(n) * (2.0 * math.pi)
        centers = np.column_stack(
            (0.5 * (width - 1) + r * np.cos(phi), 0.5 * (height - 1) + r * np.sin(phi))
        )
        diam_mm = spec.size_mm * np.exp(spec.size_spread * rng.standard_normal(n))
        return cls(
            shape=(height, width),
            centers_px=centers,
            radii_px=0.5 * diam_mm * scale,
            opacity=np.full(n, spec.opacity),
            aperture_radius_px=0.5 * spec.aperture_mm * scale,
            scatter=spec.scatter,
        )

    def canvas(self) -> tuple[tuple[int, int], int]:
        """The lens plane's canvas the particles are drawn on: its (h, w), the image padded
        by the aperture disk's reach ``pad`` on every side, and ``pad``, px."""
        pad = disk_kernel(self.aperture_radius_px).shape[0] // 2
        return (self.shape[0] + 2 * pad, self.shape[1] + 2 * pad), pad

    def own_parts(self) -> tuple[np.ndarray | None, np.ndarray]:
        """The lens's own dust (every particle but the ``dirt``): its log-transmission on
        the :meth:`canvas`, (h, w) float64 (None when no particle reaches the image), and
        its attenuation before it is floored and clipped, (H, W) float64."""
        own = len(self.radii_px) - self.dirt
        kernel = disk_kernel(self.aperture_radius_px)
        canvas, pad = self.canvas()
        centers = self.centers_px[:own] + pad
        radii, opacity = self.radii_px[:own], self.opacity[:own]
        # Only particles whose disk touches the canvas can reach the image.
        reach = radii + 1.0
        near = (
            (centers[:, 0] > -reach)
            & (centers[:, 0] < canvas[1] - 1 + reach)
            & (centers[:, 1] > -reach)
            & (centers[:, 1] < canvas[0] - 1 + reach)
            & (opacity > 0.0)
        )
        if not near.any():
            return None, np.zeros(self.shape)
        log_t = _rasterise_log_transmission(canvas, centers[near], radii[near], opacity[near])
        mask = -np.expm1(log_t)  # 1 − Π(1 − α_i cov_i): overlapping dust compounds
        return log_t, fftconvolve(mask, kernel, mode="valid")

    @functools.cached_property
    def _attenuation(self) -> np.ndarray:
        if self.dirt:
            layer = DirtLayer(self)
            layer.add(self.centers_px[-self.dirt :], self.radii_px[-self.dirt :])
            return layer.attenuation()
        return _finished(self.own_parts()[1])

    def attenuation(self) -> np.ndarray:
        """(H, W) float32 attenuation A in [0, 1]: the share of each pixel's light the dust
        blocks (computed once, then cached; read-only)."""
        return self._attenuation

    def apply(
        self,
        radiance: np.ndarray,
        sun_radiance_in_view: float | np.ndarray = 0.0,
        window: tuple[slice, slice] | None = None,
    ) -> np.ndarray:
        """The image through the dusty lens: I₀ · (1 − A) + scatter · A · E_sun.

        ``radiance``: (H, W, 3) float linear radiance, renderer units — or, with
        ``window`` ((rows, columns) slices of the image), the pixels of that window only.
        ``sun_radiance_in_view``: the direct sunlight falling on the lens, renderer units
        (1.0 for a sun of 1.0 shining on the lens; 0 when the lens is shaded or the sun is
        behind the camera), scalar or (3,) RGB. Returns float32 of ``radiance``'s shape;
        without sun it only darkens. Each pixel depends on itself alone, so a window gets
        the values of the whole image's pixels.
        """
        arr = check_radiance(radiance)
        attenuation = self.attenuation() if window is None else self.attenuation()[window]
        if arr.shape != (*attenuation.shape, 3):
            where = "" if window is None else f" (window {window!r} of the lens's image)"
            raise ValueError(
                f"radiance must have shape {(*attenuation.shape, 3)}{where}, got {arr.shape}"
            )
        sun = np.asarray(sun_radiance_in_view, dtype=np.float32)
        if sun.shape not in ((), (3,)) or not np.all(np.isfinite(sun) & (sun >= 0.0)):
            raise ValueError(
                "sun_radiance_in_view must be a finite scalar or (3,) RGB >= 0, "
                f"got {sun_radiance_in_view!r}"
            )
        att = attenuation[..., None]
        with np.errstate(invalid="ignore"):
            out = arr * (1.0 - att)
        if not math.isfinite(float(arr.max(initial=0.0))):
            out[np.isnan(out)] = 0.0  # infinite light behind fully opaque dust: blocked
        if self.scatter > 0.0 and np.any(sun > 0.0):
            out += att * (np.float32(self.scatter) * sun)
        return out


# -- dirt that accumulates ---------------------------------------------------------------


def lens_dirt_count(lens_dirt_per_dose: float, dose: float) -> int:
    """Dirt particles on a lens after a dust dose ``dose`` (particles·s/m³):
    round(lens_dirt_per_dose · dose), at most :data:`MAX_LENS_DIRT_PARTICLES`."""
    rate, d = float(lens_dirt_per_dose), float(dose)
    if not (math.isfinite(rate) and rate >= 0.0):
        raise ValueError(f"lens_dirt_per_dose must be finite and >= 0, got {lens_dirt_per_dose!r}")
    if not (math.isfinite(d) and d >= 0.0):
        raise ValueError(f"dose must be finite and >= 0 particles·s/m³, got {dose!r}")
    return min(MAX_LENS_DIRT_PARTICLES, math.floor(rate * d + 0.5))


def lens_particle_count(spec: LensDustSpec, lens_dirt_per_dose: float, dose: float) -> int:
    """Particles on a lens at dust dose ``dose``: ``spec.count`` + :func:`lens_dirt_count`."""
    return int(spec.count) + lens_dirt_count(lens_dirt_per_dose, dose)


def lens_dirt_seed(seed: int, camera_name: str, lens_index: int) -> np.random.SeedSequence:
    """The seed of one lens's dirt: from the world's ``seed``, the camera's name (its
    CRC-32) and the lens (0 = left, 1 = right), under a spawn key of its own."""
    if not (isinstance(lens_index, int) and lens_index >= 0):
        raise ValueError(f"lens_index must be an integer >= 0, got {lens_index!r}")
    name = zlib.crc32(camera_name.encode("utf-8"))
    return np.random.SeedSequence([int(seed), name, lens_index], spawn_key=(_LENS_DIRT_KEY,))


def dirt_particles(
    spec: LensDustSpec, shape: tuple[int, int], count: int, seed: np.random.SeedSequence
) -> tuple[np.ndarray, np.ndarray]:
    """The first ``count`` particles of the dirt sequence of ``seed``: centres (count, 2)
    and radii (count,) float64, px, placed and sized as :meth:`LensDust.sample` places
    them. Particle i comes from block i // :data:`DIRT_BLOCK_PARTICLES`, drawn from its own
    child of ``seed``, so it does not depend on ``count`` (the prefix property)."""
    n = int(count)
    if not 0 <= n <= MAX_LENS_DIRT_PARTICLES:
        raise ValueError(
            f"count must be in [0, {MAX_LENS_DIRT_PARTICLES:,}] dirt particles, got {count!r}"
        )
    height, width = (int(s) for s in shape)
    scale = px_per_mm((height, width), spec.lens_diameter_mm)
    lens_radius = 0.5 * math.hypot(height, width)
    centres, radii = [], []
    for block in range(-(-n // DIRT_BLOCK_PARTICLES)):
        child = np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, block))
        rng = np.random.default_rng(child)
        size = DIRT_BLOCK_PARTICLES
        r = lens_radius * np.sqrt(rng.random(size))
        phi = rng.random(size) * (2.0 * math.pi)
        diam_mm = spec.size_mm * np.exp(spec.size_spread * rng.standard_normal(size))
        centres.append(
            np.column_stack(
                (0.5 * (width - 1) + r * np.cos(phi), 0.5 * (height - 1) + r * np.sin(phi))
            )
        )
        radii.append(0.5 * diam_mm * scale)
    if not centres:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(centres)[:n], np.concatenate(radii)[:n]


def dirty_lens(
    base: LensDust | None,
    spec: LensDustSpec,
    shape: tuple[int, int],
    count: int,
    seed: np.random.SeedSequence,
) -> LensDust | None:
    """``base`` (the lens's own dust, :meth:`LensDust.sample` of ``spec``, or None when
    ``spec.count`` is 0) with the first ``count`` dirt particles of ``seed`` added, of
    ``spec.opacity``. ``count`` 0 returns ``base`` itself."""
    if int(count) == 0:
        return base
    height, width = (int(s) for s in shape)
    centres, radii = dirt_particles(spec, (height, width), count, seed)
    opacity = np.full(len(radii), spec.opacity)
    if base is None:
        scale = px_per_mm((height, width), spec.lens_diameter_mm)
        return LensDust(
            shape=(height, width),
            centers_px=centres,
            radii_px=radii,
            opacity=opacity,
            aperture_radius_px=0.5 * spec.aperture_mm * scale,
            scatter=spec.scatter,
            dirt=len(radii),
        )
    if base.shape != (height, width):
        raise ValueError(f"base lens is {base.shape}, the dirt's image is {(height, width)}")
    if base.dirt:
        raise ValueError("base must be a lens's own dust, without dirt")
    return LensDust(
        shape=base.shape,
        centers_px=np.concatenate([base.centers_px, centres]),
        radii_px=np.concatenate([base.radii_px, radii]),
        opacity=np.concatenate([base.opacity, opacity]),
        aperture_radius_px=base.aperture_radius_px,
        scatter=base.scatter,
        dirt=len(radii),
    )


class DirtLayer:
    """The attenuation of one lens as dirt particles are added to it, kept up to date
    rather than recomputed (:mod:`sensors.dirt_kernel`): the attenuation after n
    particles is the same bytes whether they were added at once or a few at a time, and
    the same as :meth:`LensDust.attenuation` of the lens with those n as its ``dirt``.

    The lens's own dust is convolved once (:meth:`LensDust.own_parts`); the dirt adds to
    the opacity where the own dust lets light through (the two compound as any
    overlapping particles do), and that addition is convolved with the aperture disk in
    fixed point. Dirt particles all have the opacity of the lens's dust spec.
    """

    def __init__(self, lens: LensDust) -> None:
        """``lens``: the lens the dirt lands on; its ``dirt`` particles, if any, are not
        part of it here (add them)."""
        self.shape = lens.shape
        self.opacity = float(lens.opacity[-1]) if lens.dirt else None
        self._lens = lens
        canvas, self._pad = lens.canvas()
        log_own, self._own = lens.own_parts()
        self._transmission = np.ones(canvas) if log_own is None else np.exp(log_own)
        coverage = disk_coverage(lens.aperture_radius_px)
        self._scale = 1.0 / (OPACITY_UNITS * float(coverage.sum()))
        whole = coverage == 1.0
        rows = coverage.shape[0]
        self._run_lo = np.full(rows, 1, dtype=np.int64)
        self._run_hi = np.zeros(rows, dtype=np.int64)
        part_j, part_c, part_start = [], [], [0]
        for i in range(rows):
            cols = np.flatnonzero(whole[i])
            if cols.size:
                self._run_lo[i], self._run_hi[i] = cols[0], cols[-1]
            partial = np.flatnonzero((coverage[i] > 0.0) & ~whole[i])
            part_j.extend(partial.tolist())
            part_c.extend(coverage[i, partial].tolist())
            part_start.append(len(part_j))
        self._part_j = np.array(part_j, dtype=np.int64)
        self._part_c = np.array(part_c, dtype=np.float64)
        self._part_start = np.array(part_start, dtype=np.int64)
        self._log_t = np.zeros(canvas)
        self._touched = np.zeros(canvas, dtype=np.bool_)
        self._share = np.zeros(canvas, dtype=np.int64)
        height, width = self.shape
        self._runs = np.zeros((height, width + 1), dtype=np.int64)
        self._parts = np.zeros((height, width), dtype=np.int64)
        self.count = 0

    def add(
        self, centres_px: np.ndarray, radii_px: np.ndarray, opacity: float | None = None
    ) -> None:
        """Adds dirt particles after those already added: centres (n, 2) and radii (n,)
        float64 image px (as :func:`dirt_particles` gives them), of opacity ``opacity``
        (default: the lens's dirt's, else its dust's)."""
        centres = np.ascontiguousarray(centres_px, dtype=np.float64).reshape(-1, 2)
        radii = np.ascontiguousarray(radii_px, dtype=np.float64).reshape(-1)
        if radii.shape != (centres.shape[0],) or not (
            np.all(np.isfinite(centres)) and np.all(np.isfinite(radii) & (radii >= 0.0))
        ):
            raise ValueError("dirt particles need finite (n, 2) centres and (n,) radii >= 0 px")
        if opacity is None:
            opacity = self.opacity if self.opacity is not None else float(self._lens.opacity[0])
        canvas = self._log_t.shape
        box = np.array([canvas[0], -1, canvas[1], -1], dtype=np.int64)
        add_particles(
            self._log_t,
            self._touched,
            centres + self._pad,
            radii,
            np.full(len(radii), float(opacity)),
            _MAX_OPACITY,
            box,
        )
        rescatter(
            self._transmission,
            self._log_t,
            self._touched,
            self._share,
            self._run_lo,
            self._run_hi,
            self._part_start,
            self._part_j,
            self._part_c,
            self._runs,
            self._parts,
            box,
        )
        self.count += len(radii)

    def attenuation(self) -> np.ndarray:
        """(H, W) float32 read-only attenuation in [0, 1] of the lens with the dirt added
        so far."""
        dirt = np.cumsum(self._runs[:, :-1], axis=1)
        dirt += self._parts
        return _finished(self._own + dirt * self._scale)


class GatheringLens:
    """One lens gathering dirt over a run: :meth:`at` gives the lens with the first
    ``count`` particles of its dirt sequence, extending one :class:`DirtLayer` while the
    count grows (the bytes of :func:`dirty_lens`, at a fraction of the cost)."""

    def __init__(
        self,
        base: LensDust | None,
        spec: LensDustSpec,
        shape: tuple[int, int],
        seed: np.random.SeedSequence,
    ) -> None:
        self.base, self._spec, self._shape, self._seed = base, spec, shape, seed
        self._layer: DirtLayer | None = None
        self._last: LensDust | None = None

    def at(self, count: int) -> LensDust | None:
        """The lens with ``count`` dirt particles (``base`` itself at 0)."""
        lens = dirty_lens(self.base, self._spec, self._shape, count, self._seed)
        if lens is None or lens.dirt == 0:
            return lens
        if self._last is not None and self._last.dirt == lens.dirt:
            return self._last
        if self._layer is None or self._layer.count > lens.dirt:
            self._layer = DirtLayer(lens)
        done = self._layer.count
        self._layer.add(
            lens.centers_px[len(lens.radii_px) - lens.dirt + done :],
            lens.radii_px[len(lens.radii_px) - lens.dirt + done :],
        )
        object.__setattr__(lens, "_attenuation", self._layer.attenuation())
        self._last = lens
        return lens


def combine_velocity_world_mps(world: WorldState) -> np.ndarray:
    """(3,) float64 the combine's velocity, world m/s: the scenario's ground speed along
    +x (the world frame's travel direction); zero for a world made by hand (no
    ``motion``), which stands still."""
    if world.motion is None:
        return np.zeros(3)
    return np.array([float(world.motion.scenario.ground_speed_mps), 0.0, 0.0])


def camera_dust_dose(world: WorldState, position_world_m: np.ndarray) -> float:
    """The dust dose a camera riding the combine has taken by ``world.t_s``,
    particles·s/m³: :meth:`scenes.plume.DustPlume.dose` along the straight path through
    ``position_world_m`` ((3,) world m, where it is at ``world.t_s``) at the combine's
    velocity. 0 without a plume."""
    if world.plume is None:
        return 0.0
    return world.plume.dose(
        np.asarray(position_world_m, dtype=np.float64),
        combine_velocity_world_mps(world),
        world.t_s,
    )
