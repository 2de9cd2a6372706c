"""The cart's rim in the left image: model-based edge search along the predicted outline.

A wall top whose long side runs along the stereo baseline gives SGBM nothing to match
(:mod:`ipm_eval.perception.rim_tracker`, "Stereo geometry"), but its two edges still stand
out in the image: the seed finds the cart by its edges (section 3.3.4, "cart edge
detection"). This module measures them for the rim fit, in the manner of RAPiD and of
moving-edge trackers:

**The model** (:func:`rim_edge_model`). The wall top is the flat ring at ``z = rim_z_m``
(cart frame) between the interior ``|x| ≤ L/2, |y| ≤ W/2`` and its outer edge
:func:`~ipm_eval.perception.rim_tracker.rim_top_width_m` further out (the built wall and
its rim lip, :func:`render.vehicles.cart_body`). Its eight edges, an inner and an outer one
for each side −y, +y, −x, +x, are straight 3-D segments. Seen from above the rim plane
none of them is hidden by the cart itself; what stands above the rim (the auger, the
stream, grain heaped over the rim, dust) can hide parts of them.

**Samples** (:func:`edge_samples`). Each edge is clipped to the camera's front
(:data:`MIN_SAMPLE_DEPTH_M`), projected and sampled every :data:`SAMPLE_STEP_PX` px of its
image; a sample keeps its cart-frame point, its image point and the image normal of the
projected edge, pointing to the projection of the cart's outside.

**The search** (:func:`search_edges`). Along each sample's normal, within a search range
(:data:`SEARCH_RANGES_PX`, one per stage of the fit), the grey level is read by bilinear
interpolation every pixel and differenced (each difference of two neighbours sits half
way between them, so two edges 2 px apart stay apart); the candidates are the local maxima
of the difference of the edge's polarity at least :data:`MIN_EDGE_GRADIENT_GREY` strong,
refined to sub-pixel by a parabola. The wide stages take the strongest candidate
(the pose is still off by more than the spacing of neighbouring edges), the narrow ones the
nearest (the inner and outer edge of a far wall top lie 2–3 px apart with the same
polarity).

**Polarity** (:func:`edge_polarity`). Which side of an edge is brighter depends on the
light and on what lies beyond the paint: the rendered red paint reads darker than the
ground and the grain in grey, but lighter than its own shaded inner face, and the near wall
top can match the bare floor behind it. So each edge's polarity (the sign of the grey
level's derivative toward the cart's outside) is measured on the image, from the strongest
unsigned candidates of the fit's first stage, and held for its later stages; an edge whose
candidates disagree in sign (:data:`POLARITY_CONSISTENCY`) stays unsigned.

**The residuals** (:func:`edge_normal_equations`). The residual of a sample is the distance
along its normal from its predicted image point to the edge found, px; its derivative with
respect to the pose perturbation ``T ← T @ exp(ξ)``, ξ = (t, ω) in the cart frame, is
``nᵀ ∂π/∂X R (I, −[P]×)``. The Gauss-Newton of :func:`~ipm_eval.perception.rim_tracker.fit_rim`
adds these normal equations, each sample weighted by ``1/σ²`` with σ the stage's
:data:`EDGE_SIGMAS_PX` and by Huber's weight, to those of the stereo points.

**Found** (the edge counts of a fit). A sample is an inlier when an edge was found within
:data:`EDGE_INLIER_PX` of its prediction; an edge counts as found when at least
:data:`MIN_FOUND_SHARE` of its samples in the image are inliers (the ground's and the
grain's texture offer a candidate near a random line now and then, never along most of
it), and a side's count is the inliers of its found edges.

:func:`rim_plane_edge_points` gives the coarse search of the fit the image's strong edges
laid on the prior's rim plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from scenes.running_gear import RIM_LIP_OUT_M, cart_wall_m
from scenes.specs import CartSpec
from sensors.stereo import StereoCamera

# -- constants ------------------------------------------------------------------------------

#: Spacing of the samples along a projected edge, px. Chosen: a long rim 1000 px long gets
#: ~125 samples, enough to average the edge's pixel steps; the search then costs well under
#: a millisecond per Gauss-Newton iteration.
SAMPLE_STEP_PX = 8.0
#: Most samples per edge (chosen: bounds the cost of an edge seen end-on close to the lens).
MAX_SAMPLES_PER_EDGE = 256
#: Nearest depth of a sampled edge point, m (chosen: nothing of the cart is nearer the lens;
#: it keeps the projection finite).
MIN_SAMPLE_DEPTH_M = 0.3
#: The search ranges along the normal, ± px, one per stage of the fit (the stages of
#: ``rim_tracker.GATES_M``). Chosen: the first holds the coarse search's error (its 0.3 m
#: gate is ~18 px at 5 m with f ≈ 298 px); each later one about halves, as the gates do,
#: down to 3 px, just over the found edges' spread.
SEARCH_RANGES_PX = (24, 12, 6, 3)
#: Stages from which the nearest candidate is taken rather than the strongest (chosen: at
#: ±6 px the pose is within the 2–3 px spacing of a far wall top's two edges).
NEAREST_FROM_STAGE = 2
#: Least step of the grey level between neighbouring samples along the normal at a
#: candidate, grey levels per px. Chosen: the rim's edges are steps of 30–130 grey levels on
#: the default scenario's formed frames (the weakest, a front wall top against its inner
#: face, ~10); the ground's texture reaches 8 per px at its 90th percentile.
MIN_EDGE_GRADIENT_GREY = 10.0
#: An edge's polarity is taken when the sum of its candidates' signed derivatives is at
#: least this share of the sum of their magnitudes (chosen: two thirds of them agree).
POLARITY_CONSISTENCY = 0.33
#: Noise of a found edge along the normal, px, per stage of the fit. Chosen: the last is
#: half a pixel, the step of an edge rendered without anti-aliasing; the wide stages take a
#: quarter of their search range, so that while the strongest edge in range may still be a
#: neighbour of the right one (a near wall top's outer edge, 9 px from its inner one when
#: that shows no contrast) the stereo points hold the pose and the edges only draw it in.
EDGE_SIGMAS_PX = (6.0, 3.0, 1.5, 0.5)
#: Huber's constant, in units of a stage's :data:`EDGE_SIGMAS_PX` (the usual 1.345).
EDGE_HUBER_K = 1.345
#: A sample is an inlier when its edge was found within this of its prediction, px
#: (chosen: 3 σ).
EDGE_INLIER_PX = 1.5
#: Least share of an edge's samples that must be inliers for it to count as found (chosen:
#: texture near a random line passes ~15 % of samples; a visible rim edge 80–100 %).
MIN_FOUND_SHARE = 0.5
#: Least edge samples of a side in the image for its edges' absence to count against it
#: (chosen: twice ``rim_tracker.MIN_SIDE_EDGE_INLIERS``, so that a side whose found edge
#: would count as seen is surely in view).
MIN_SAMPLES_IN_VIEW = 40
#: Least height of the camera above the rim plane for the edges to be used, m (chosen: below
#: it the wall tops are seen edge-on and their edges merge).
MIN_CAMERA_HEIGHT_ABOVE_RIM_M = 0.3
#: Canny thresholds of :func:`rim_plane_edge_points`, on OpenCV's 3 × 3 Sobel (8 × the grey
#: level's derivative per px). Chosen: the high one is a 25-grey step, the low one a
#: 12-grey step, above most of the ground's texture.
CANNY_LOW = 100.0
CANNY_HIGH = 200.0

#: The edges of :func:`rim_edge_model`: (side, kind) with sides as ``rim_tracker.SIDES``
#: (0 −y, 1 +y, 2 −x, 3 +x) and kind 0 inner, 1 outer.
EDGES = tuple((side, kind) for side in range(4) for kind in range(2))


def rim_edge_model(cart: CartSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eight edges of the wall tops (:data:`EDGES`), cart frame: ((8, 3) float64 first
    ends, (8, 3) last ends, m; (8, 3) unit outward normals, the cart's outside)."""
    w = cart_wall_m(cart) + RIM_LIP_OUT_M
    hx, hy, z = 0.5 * cart.length_m, 0.5 * cart.width_m, cart.rim_z_m
    first, last, outward = [], [], []
    for side, kind in EDGES:
        off = w if kind == 1 else 0.0
        sign = -1.0 if side in (0, 2) else 1.0
        if side < 2:
            y = sign * (hy + off)
            first.append((-(hx + off), y, z))
            last.append((hx + off, y, z))
            outward.append((0.0, sign, 0.0))
        else:
            x = sign * (hx + off)
            first.append((x, -(hy + off), z))
            last.append((x, hy + off, z))
            outward.append((sign, 0.0, 0.0))
    return np.array(first), np.array(last), np.array(outward)


@dataclass(frozen=True, eq=False)
class RimImage:
    """The left image and its intrinsics, as the edge search reads them.

    grey: (H, W) uint8, C-contiguous. intrinsics: (4,) float64 fx, fy, cx, cy, px (the rig's
    left camera: square pixels, no skew).
    """

    grey: np.ndarray
    intrinsics: np.ndarray

    @classmethod
    def from_rig(cls, left_grey: np.ndarray, stereo: StereoCamera) -> RimImage:
        """The image ``left_grey`` ((H, W) uint8 of ``stereo.left``) with its intrinsics."""
        if not isinstance(stereo, StereoCamera):
            raise ValueError(f"stereo must be a StereoCamera, got {type(stereo).__name__}")
        a = np.asarray(left_grey)
        if a.dtype != np.uint8 or a.ndim != 2:
            raise ValueError(
                f"left_grey must be an (H, W) uint8 grey image, got dtype {a.dtype}, "
                f"shape {a.shape}"
            )
        if a.shape != (stereo.height, stereo.width):
            raise ValueError(
                f"left_grey must be {stereo.height} × {stereo.width} px (the stereo rig), "
                f"got {a.shape[0]} × {a.shape[1]}"
            )
        cam = stereo.left
        return cls(np.ascontiguousarray(a), np.array([cam.fx, cam.fy, cam.cx, cam.cy]))


@dataclass(frozen=True, eq=False)
class EdgeSamples:
    """Samples of the projected edges (:func:`edge_samples`).

    points_cart: (n, 3) float64 cart-frame points on the edges, m. uv: (n, 2) float64 their
    image points, px. normal: (n, 2) float64 unit image normals toward the cart's outside.
    edge: (n,) int64 index into :data:`EDGES`.
    """

    points_cart: np.ndarray
    uv: np.ndarray
    normal: np.ndarray
    edge: np.ndarray


def camera_above_rim(T_cam_cart: np.ndarray, cart: CartSpec) -> bool:
    """True when the camera of ``T_cam_cart`` ((4, 4) float, m) is at least
    :data:`MIN_CAMERA_HEIGHT_ABOVE_RIM_M` above the rim plane, where the edges are used."""
    R, t = T_cam_cart[:3, :3], T_cam_cart[:3, 3]
    return bool(-(R[:, 2] @ t) - cart.rim_z_m >= MIN_CAMERA_HEIGHT_ABOVE_RIM_M)


@numba.njit(cache=True)
def _project(M: np.ndarray, k: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    X = M[0, 0] * p[0] + M[0, 1] * p[1] + M[0, 2] * p[2] + M[0, 3]
    Y = M[1, 0] * p[0] + M[1, 1] * p[1] + M[1, 2] * p[2] + M[1, 3]
    Z = M[2, 0] * p[0] + M[2, 1] * p[1] + M[2, 2] * p[2] + M[2, 3]
    return k[0] * X / Z + k[2], k[1] * Y / Z + k[3], Z


@numba.njit(cache=True)
def _edge_samples(
    first: np.ndarray,
    last: np.ndarray,
    outward: np.ndarray,
    M: np.ndarray,
    k: np.ndarray,
    width: int,
    height: int,
    step_px: float,
    max_per_edge: int,
    min_depth_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n_edges = first.shape[0]
    P = np.empty((n_edges * max_per_edge, 3))
    uv = np.empty((n_edges * max_per_edge, 2))
    nrm = np.empty((n_edges * max_per_edge, 2))
    edge = np.empty(n_edges * max_per_edge, dtype=np.int64)
    n = 0
    a = np.empty(3)
    b = np.empty(3)
    q = np.empty(3)
    for e in range(n_edges):
        # Clip the segment to Z >= min_depth (Z is affine along it).
        za = M[2, 0] * first[e, 0] + M[2, 1] * first[e, 1] + M[2, 2] * first[e, 2] + M[2, 3]
        zb = M[2, 0] * last[e, 0] + M[2, 1] * last[e, 1] + M[2, 2] * last[e, 2] + M[2, 3]
        s0, s1 = 0.0, 1.0
        if za < min_depth_m and zb < min_depth_m:
            continue
        if za < min_depth_m:
            s0 = (min_depth_m - za) / (zb - za)
        elif zb < min_depth_m:
            s1 = (min_depth_m - za) / (zb - za)
        for i in range(3):
            a[i] = first[e, i] + s0 * (last[e, i] - first[e, i])
            b[i] = first[e, i] + s1 * (last[e, i] - first[e, i])
        ua, va, _ = _project(M, k, a)
        ub, vb, _ = _project(M, k, b)
        length = math.hypot(ub - ua, vb - va)
        m = min(max(math.ceil(length / step_px), 1), max_per_edge)
        for j in range(m):
            s = (j + 0.5) / m
            for i in range(3):
                q[i] = a[i] + s * (b[i] - a[i])
            u, v, _ = _project(M, k, q)
            if not (0.0 <= u <= width - 1.0 and 0.0 <= v <= height - 1.0):
                continue
            # The image direction of the edge at q, and the side the outside projects to.
            for i in range(3):
                q[i] += 1e-3 * (b[i] - a[i])
            u1, v1, _ = _project(M, k, q)
            for i in range(3):
                q[i] += -1e-3 * (b[i] - a[i]) + 1e-2 * outward[e, i]
            u2, v2, _ = _project(M, k, q)
            du, dv = u1 - u, v1 - v
            norm = math.hypot(du, dv)
            if not norm > 0.0:
                continue
            nu, nv = -dv / norm, du / norm
            if nu * (u2 - u) + nv * (v2 - v) < 0.0:
                nu, nv = -nu, -nv
            for i in range(3):
                P[n, i] = a[i] + s * (b[i] - a[i])
            uv[n, 0], uv[n, 1] = u, v
            nrm[n, 0], nrm[n, 1] = nu, nv
            edge[n] = e
            n += 1
    return P[:n].copy(), uv[:n].copy(), nrm[:n].copy(), edge[:n].copy()


def edge_samples(image: RimImage, T_cam_cart: np.ndarray, cart: CartSpec) -> EdgeSamples:
    """The samples of the rim's edges for the cart at ``T_cam_cart`` ((4, 4) float, m, left
    camera frame) in ``image`` (module docstring): those in front of the camera whose image
    point lies in the image."""
    first, last, outward = rim_edge_model(cart)
    h, w = image.grey.shape
    P, uv, nrm, edge = _edge_samples(
        first,
        last,
        outward,
        np.ascontiguousarray(T_cam_cart, dtype=np.float64),
        image.intrinsics,
        w,
        h,
        SAMPLE_STEP_PX,
        MAX_SAMPLES_PER_EDGE,
        MIN_SAMPLE_DEPTH_M,
    )
    return EdgeSamples(P, uv, nrm, edge)


@numba.njit(cache=True)
def _bilinear(grey: np.ndarray, u: float, v: float) -> float:
    h, w = grey.shape
    if not (0.0 <= u <= w - 1.0 and 0.0 <= v <= h - 1.0):
        return math.nan
    i0 = min(int(v), h - 2) if h > 1 else 0
    j0 = min(int(u), w - 2) if w > 1 else 0
    a, b = v - i0, u - j0
    i1, j1 = min(i0 + 1, h - 1), min(j0 + 1, w - 1)
    top = (1.0 - b) * grey[i0, j0] + b * grey[i0, j1]
    bottom = (1.0 - b) * grey[i1, j0] + b * grey[i1, j1]
    return (1.0 - a) * top + a * bottom


@numba.njit(cache=True)
def _search(
    grey: np.ndarray,
    uv: np.ndarray,
    normal: np.ndarray,
    edge: np.ndarray,
    polarity: np.ndarray,
    range_px: int,
    nearest: bool,
    min_gradient: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = uv.shape[0]
    offset = np.zeros(n)
    signed = np.zeros(n)
    found = np.zeros(n, dtype=np.bool_)
    # Grey levels at offsets −range−1 … range+1; differences d[k] = g[k+1] − g[k] sit at
    # offsets k − range − 0.5, so d[1 … 2·range] cover −range+0.5 … range−0.5 with a
    # neighbour on each side.
    m = 2 * range_px + 3
    line = np.empty(m)
    d = np.empty(m - 1)
    for i in range(n):
        u0, v0, nu, nv = uv[i, 0], uv[i, 1], normal[i, 0], normal[i, 1]
        for k in range(m):
            t = k - range_px - 1
            line[k] = _bilinear(grey, u0 + t * nu, v0 + t * nv)
        pol = polarity[edge[i]]
        for k in range(m - 1):
            step = line[k + 1] - line[k]
            d[k] = step * pol if pol != 0.0 else abs(step)
        best_k = -1
        best_score = 0.0
        for k in range(1, m - 2):
            s = d[k]
            if not (s >= min_gradient and s >= d[k - 1] and s > d[k + 1]):  # NaN fails
                continue
            at = k - range_px - 0.5
            score = -abs(at) if nearest else s
            if best_k < 0 or score > best_score:
                best_k, best_score = k, score
        if best_k < 0:
            continue
        sl, s, sr = d[best_k - 1], d[best_k], d[best_k + 1]
        denom = sl - 2.0 * s + sr
        delta = 0.5 * (sl - sr) / denom if denom < 0.0 else 0.0
        offset[i] = best_k - range_px - 0.5 + min(max(delta, -0.5), 0.5)
        signed[i] = line[best_k + 1] - line[best_k]
        found[i] = True
    return offset, signed, found


def search_edges(
    image: RimImage,
    samples: EdgeSamples,
    range_px: int,
    polarity: np.ndarray,
    nearest: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edge found along each sample's normal (module docstring): ((n,) float64 offset
    from the sample's image point along its normal, px; (n,) float64 the grey level's
    derivative there, grey levels per px; (n,) bool found). polarity: (8,) float −1, 0
    (either sign) or +1 per edge of :data:`EDGES`: the sign of the derivative toward the
    outside an edge must have. nearest: take the candidate nearest the prediction, else
    the strongest."""
    if not (isinstance(range_px, int | np.integer) and range_px >= 1):
        raise ValueError(f"range_px must be an integer >= 1 px, got {range_px!r}")
    pol = np.asarray(polarity, dtype=np.float64)
    if pol.shape != (len(EDGES),):
        raise ValueError(f"polarity must have shape ({len(EDGES)},), got {pol.shape}")
    return _search(
        image.grey,
        samples.uv,
        samples.normal,
        samples.edge,
        pol,
        int(range_px),
        bool(nearest),
        MIN_EDGE_GRADIENT_GREY,
    )


def edge_polarity(samples: EdgeSamples, signed: np.ndarray, found: np.ndarray) -> np.ndarray:
    """(8,) float64 polarity per edge (module docstring) from an unsigned search: the sign of
    the sum of the found derivatives where they agree by :data:`POLARITY_CONSISTENCY`, else
    0."""
    e = samples.edge[found]
    g = signed[found]
    total = np.bincount(e, weights=g, minlength=len(EDGES))
    magnitude = np.bincount(e, weights=np.abs(g), minlength=len(EDGES))
    agree = np.abs(total) >= POLARITY_CONSISTENCY * magnitude
    return np.where(agree & (magnitude > 0.0), np.sign(total), 0.0)


@numba.njit(cache=True)
def _normal_equations(
    P: np.ndarray,
    normal: np.ndarray,
    edge: np.ndarray,
    offset: np.ndarray,
    found: np.ndarray,
    M: np.ndarray,
    k: np.ndarray,
    sigma_px: float,
    huber_k: float,
    gate_px: float,
    inlier_px: float,
    n_edges: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, int]:
    H = np.zeros((6, 6))
    g = np.zeros(6)
    inliers = np.zeros(n_edges, dtype=np.int64)
    seen = np.zeros(n_edges, dtype=np.int64)
    sum_r2 = 0.0
    n_in = 0
    J = np.empty(6)
    for i in range(P.shape[0]):
        seen[edge[i]] += 1
        if not found[i] or abs(offset[i]) > gate_px:
            continue
        r = -offset[i]
        x, y, z = P[i, 0], P[i, 1], P[i, 2]
        X = M[0, 0] * x + M[0, 1] * y + M[0, 2] * z + M[0, 3]
        Y = M[1, 0] * x + M[1, 1] * y + M[1, 2] * z + M[1, 3]
        Z = M[2, 0] * x + M[2, 1] * y + M[2, 2] * z + M[2, 3]
        nu, nv = normal[i, 0], normal[i, 1]
        # a = nᵀ ∂π/∂X (camera frame), b = Rᵀ a (cart frame).
        a0 = nu * k[0] / Z
        a1 = nv * k[1] / Z
        a2 = -(nu * k[0] * X + nv * k[1] * Y) / (Z * Z)
        b0 = M[0, 0] * a0 + M[1, 0] * a1 + M[2, 0] * a2
        b1 = M[0, 1] * a0 + M[1, 1] * a1 + M[2, 1] * a2
        b2 = M[0, 2] * a0 + M[1, 2] * a1 + M[2, 2] * a2
        # ∂r/∂t = b, ∂r/∂ω = P × b.
        J[0], J[1], J[2] = b0, b1, b2
        J[3] = y * b2 - z * b1
        J[4] = z * b0 - x * b2
        J[5] = x * b1 - y * b0
        u = abs(r) / sigma_px
        w = (1.0 if u <= huber_k else huber_k / u) / (sigma_px * sigma_px)
        for j in range(6):
            g[j] += w * r * J[j]
            for m in range(j, 6):
                H[j, m] += w * J[j] * J[m]
        if abs(r) <= inlier_px:
            inliers[edge[i]] += 1
            sum_r2 += r * r
            n_in += 1
    for j in range(6):
        for m in range(j):
            H[j, m] = H[m, j]
    return H, g, inliers, seen, sum_r2, n_in


@dataclass(frozen=True, eq=False)
class EdgeEquations:
    """The edge residuals' share of one Gauss-Newton step (:func:`edge_normal_equations`).

    H: (6, 6) and g: (6,) float64 normal equations in ξ = (t, ω), with noise and Huber
    weights. edge_inliers, edge_samples: (8,) int64 inliers and samples in the image per
    edge of :data:`EDGES`. sum_r2_px2: Σ r² of the inliers, px². n_inliers: their count.
    """

    H: np.ndarray
    g: np.ndarray
    edge_inliers: np.ndarray
    edge_samples: np.ndarray
    sum_r2_px2: float
    n_inliers: int

    def side_inliers(self) -> tuple[int, int, int, int]:
        """Inliers per side (``rim_tracker.SIDES``), counting only found edges (at least
        :data:`MIN_FOUND_SHARE` of their samples inliers)."""
        found = self.edge_inliers >= MIN_FOUND_SHARE * np.maximum(self.edge_samples, 1)
        found &= self.edge_inliers > 0
        per_edge = np.where(found, self.edge_inliers, 0)
        s = per_edge.reshape(4, 2).sum(axis=1)
        return (int(s[0]), int(s[1]), int(s[2]), int(s[3]))

    def sides_missed(self) -> tuple[bool, bool, bool, bool]:
        """Per side (``rim_tracker.SIDES``): True when its edges have at least
        :data:`MIN_SAMPLES_IN_VIEW` samples in the image and neither is found. A wall top in
        view shows at least one of its edges, so points claiming such a side are something
        else at rim height (the spout, grain heaped to the rim)."""
        found = (self.edge_inliers >= MIN_FOUND_SHARE * np.maximum(self.edge_samples, 1)) & (
            self.edge_inliers > 0
        )
        in_view = self.edge_samples.reshape(4, 2).sum(axis=1) >= MIN_SAMPLES_IN_VIEW
        missed = in_view & ~found.reshape(4, 2).any(axis=1)
        return (bool(missed[0]), bool(missed[1]), bool(missed[2]), bool(missed[3]))


def edge_normal_equations(
    samples: EdgeSamples,
    offset: np.ndarray,
    found: np.ndarray,
    T_cam_cart: np.ndarray,
    image: RimImage,
    gate_px: float,
    sigma_px: float,
) -> EdgeEquations:
    """The normal equations of the found edges within ``gate_px`` of their samples, each
    with noise ``sigma_px``, for the perturbation ``T_cam_cart @ exp(ξ)`` (module
    docstring)."""
    H, g, inliers, seen, sum_r2, n_in = _normal_equations(
        samples.points_cart,
        samples.normal,
        samples.edge,
        offset,
        found,
        np.ascontiguousarray(T_cam_cart, dtype=np.float64),
        image.intrinsics,
        float(sigma_px),
        EDGE_HUBER_K,
        float(gate_px),
        EDGE_INLIER_PX,
        len(EDGES),
    )
    return EdgeEquations(H, g, inliers, seen, sum_r2, n_in)


def rim_plane_edge_points(image: RimImage, T_cam_cart: np.ndarray, cart: CartSpec) -> np.ndarray:
    """(n, 3) float64 left-camera-frame points (m) where the rays of the image's strong
    edge pixels (Canny, :data:`CANNY_LOW` / :data:`CANNY_HIGH`) meet the rim plane of the
    cart at ``T_cam_cart``: the rim's edges land on its wall tops' borders, to within the
    prior's height and tilt error, and so join the stereo points in the coarse search.
    Empty when the camera is not above the rim plane (:func:`camera_above_rim`)."""
    if not camera_above_rim(T_cam_cart, cart):
        return np.empty((0, 3))
    edges = cv2.Canny(image.grey, CANNY_LOW, CANNY_HIGH, L2gradient=True)
    v, u = np.nonzero(edges)
    fx, fy, cx, cy = image.intrinsics
    rays = np.column_stack([(u - cx) / fx, (v - cy) / fy, np.ones(len(u))])
    normal = T_cam_cart[:3, 2]
    offset = cart.rim_z_m + float(normal @ T_cam_cart[:3, 3])
    along = rays @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = offset / along
    hit = np.isfinite(scale) & (scale > 0.0)
    return rays[hit] * scale[hit, None]
