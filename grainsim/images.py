"""Writing images a user opens: sRGB colour, false-colour depth, indexed label PNGs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from grainsim.dataset_format import label_palette, legend_json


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


def write_srgb_png(path: Path, rgb: np.ndarray, exposure: float | None = None) -> Path:
    Image.fromarray(linear_to_srgb8(rgb, exposure), mode="RGB").save(path, optimize=False)
    return path


def write_depth_png(path: Path, depth_m: np.ndarray) -> Path:
    """False-colour depth (turbo, near = warm); NaN (no hit) is black."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import colormaps

    depth = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(depth)
    out = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1.0, 99.0])
        scaled = np.clip((depth - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
        colours = colormaps["turbo"](1.0 - scaled[valid])[:, :3]
        out[valid] = np.round(colours * 255.0).astype(np.uint8)
    Image.fromarray(out, mode="RGB").save(path)
    return path


def write_label_png(path: Path, labels: np.ndarray) -> tuple[Path, Path]:
    """Indexed PNG (pixel value = label id, palette
    :func:`grainsim.dataset_format.label_palette`) and a JSON legend next to it
    (``<stem>_legend.json``: id → name and colour, as a dataset's ``labels_legend.json``)."""
    image = Image.fromarray(np.asarray(labels, dtype=np.uint8), mode="P")
    image.putpalette(label_palette().ravel().tolist())
    image.save(path)
    legend_path = path.with_name(f"{path.stem}_legend.json")
    legend_path.write_text(legend_json(), encoding="utf-8")
    return path, legend_path
