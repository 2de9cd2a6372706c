"""Writing images a user opens: sRGB colour, KITTI uint16 depth, label ids as 8-bit grey
PNG, and false-colour pictures of depth and labels for viewing.

The file names of :mod:`grainsim.dataset_format` mean the same here: a ``_depth.png`` is
KITTI uint16 (value = depth·256 m, 0 = invalid) and a ``_labels.png`` holds the label ids
as grey values; pictures for the eye end in ``_colour.png``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from grainsim.dataset_format import kitti_uint16, label_colours, legend_json

#: Suffix a picture for viewing adds to the stem of the file it shows.
COLOUR_SUFFIX = "_colour"
#: Percentiles of the valid depths that the false-colour scale spans (chosen: robust to
#: a few far or near outliers, so the cart's depth range fills the colour map).
DEPTH_COLOUR_PERCENTILES = (1.0, 99.0)
#: Smallest depth span the false-colour scale divides by, m (chosen: far below any
#: scene's depth range; keeps a constant-depth image finite).
MIN_DEPTH_SPAN_M = 1e-9


def linear_to_srgb8(rgb: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """Linear radiance (H, W, 3) float → sRGB (H, W, 3) uint8.

    ``exposure`` multiplies the radiance before the sRGB curve; None meters the image so
    its 99th percentile of luminance maps to full scale (a simple auto-exposure).
    """
    rgb = np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if exposure is None:
        luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
        top = float(np.percentile(luminance, 99.0)) if luminance.size else 0.0
        exposure = 1.0 / top if top > 0.0 else 1.0
    x = np.clip(rgb * exposure, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def colour_path(path: Path) -> Path:
    """The picture for viewing that goes with ``path``: ``a_depth.png`` → ``a_depth_colour.png``."""
    return path.with_name(f"{path.stem}{COLOUR_SUFFIX}{path.suffix}")


def write_srgb_png(path: Path, rgb: np.ndarray, exposure: float | None = None) -> Path:
    """Linear radiance (H, W, 3) as an sRGB PNG (:func:`linear_to_srgb8`)."""
    Image.fromarray(linear_to_srgb8(rgb, exposure), mode="RGB").save(path, optimize=False)
    return path


def write_kitti_png(path: Path, values: np.ndarray) -> Path:
    """(H, W) float depth (m) or disparity (px) as KITTI uint16 grey PNG: value =
    round(v·256), 0 = invalid (:func:`grainsim.dataset_format.kitti_uint16`)."""
    import cv2

    if not cv2.imwrite(str(path), kitti_uint16(values)):
        raise OSError(f"cannot write {path}")
    return path


def depth_colours(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) depth, m → (H, W, 3) uint8 false colour (turbo, near = warm, the scale
    spanning :data:`DEPTH_COLOUR_PERCENTILES` of the valid depths); NaN (no hit) is black."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import colormaps

    depth = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(depth)
    out = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], DEPTH_COLOUR_PERCENTILES)
        scaled = np.clip((depth[valid] - lo) / max(hi - lo, MIN_DEPTH_SPAN_M), 0.0, 1.0)
        colours = colormaps["turbo"](1.0 - scaled)[:, :3]
        out[valid] = np.round(colours * 255.0).astype(np.uint8)
    return out


def write_depth_png(path: Path, depth_m: np.ndarray) -> tuple[Path, Path]:
    """Depth (H, W), m, NaN = none, as the KITTI uint16 PNG ``path`` and its false-colour
    picture next to it (:func:`colour_path`, :func:`depth_colours`)."""
    picture = colour_path(path)
    Image.fromarray(depth_colours(depth_m), mode="RGB").save(picture, optimize=False)
    return write_kitti_png(path, depth_m), picture


def write_label_png(path: Path, labels: np.ndarray) -> tuple[Path, Path, Path]:
    """Label ids (H, W) as an 8-bit grey PNG ``path`` (pixel value = label id, as
    Cityscapes' ``labelIds``), the picture in the legend's colours next to it
    (:func:`colour_path`) and the JSON legend ``<stem>_legend.json`` (id → name and
    colour, as a dataset's ``labels_legend.json``)."""
    colours = label_colours(labels)  # checks the ids fit 8 bits
    Image.fromarray(np.asarray(labels).astype(np.uint8), mode="L").save(path, optimize=False)
    picture = colour_path(path)
    Image.fromarray(colours, mode="RGB").save(picture, optimize=False)
    legend_path = path.with_name(f"{path.stem}_legend.json")
    legend_path.write_text(legend_json(), encoding="utf-8")
    return path, picture, legend_path
