"""Figures of a closed-loop run: final profiles (as seed Fig. 6.15), Eq. 6.11 MAE over time
(Fig. 6.17), and the boot's desired, commanded and actual positions (Fig. 4.10)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ipm_eval.loop.closed_loop import LoopResult


def _floats(values: list) -> np.ndarray:
    return np.array([v if isinstance(v, float | int) else math.nan for v in values], dtype=float)


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write (no software tag: the same bytes on every matplotlib build) and close
    ``fig``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)
    return path


def write_figures(out: Path, result: LoopResult) -> list[Path]:
    """Write ``profiles.png``, ``mae.png`` and ``positions.png`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    t = _floats(result.series["t_s"])

    shown = [(k, v) for k, v in result.profiles.items() if v is not None]
    fig, axes = plt.subplots(2, len(shown), figsize=(3.2 * len(shown), 6.4), squeeze=False)
    for col, (name, heights) in enumerate(shown):
        ax = axes[0, col]
        im = ax.imshow(heights, origin="lower", aspect="auto", vmin=-2.0, vmax=0.5)
        ax.set_title(f"{name}, m from rim")
        ax.set_xlabel("cell across (y)")
        ax.set_ylabel("cell along (x)")
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax = axes[1, col]
        with warnings.catch_warnings():  # a row never seen has no mean: NaN, not drawn
            warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
            mean = np.nanmean(np.where(np.isfinite(heights), heights, np.nan), axis=1)
        ax.plot(np.arange(len(mean)), mean, label=name)
        truth = result.profiles.get("truth")
        if truth is not None and name != "truth":
            ax.plot(np.arange(len(mean)), np.nanmean(truth, axis=1), "k--", label="truth")
        ax.set_xlabel("cell along (x)")
        ax.set_ylabel("mean height across, m from rim")
        ax.legend(fontsize=7)
    fig.suptitle(f"{result.scenario} / {result.perception}: final profiles")
    written.append(_save(fig, out / "profiles.png"))

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for key, label in (
        ("mae_camera_m", "camera"),
        ("mae_model_only_m", "model only"),
        ("mae_fusion_m", "fusion"),
    ):
        y = _floats(result.series[key])
        if np.isfinite(y).any():
            ax.plot(t, 100.0 * y, label=label)
    ax.set_xlabel("time, s")
    ax.set_ylabel("Eq. 6.11 MAE, cm")
    ax.set_title(f"{result.scenario} / {result.perception}: MAE around the auger")
    ax.legend()
    written.append(_save(fig, out / "mae.png"))

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for key, label in (
        ("desired_x_m", "desired"),
        ("commanded_x_m", "commanded"),
        ("boot_x_m", "actual"),
    ):
        ax.plot(t, _floats(result.series[key]), label=label)
    on = _floats(result.series["auger_on"]) > 0
    if on.any():
        lo, hi = ax.get_ylim()
        ax.fill_between(t, lo, hi, where=on, color="0.9", step="post", label="auger on")
    ax.set_xlabel("time, s")
    ax.set_ylabel("boot x in the cart, m")
    ax.set_title(f"{result.scenario} / {result.perception}: auger position")
    ax.legend(fontsize=8)
    written.append(_save(fig, out / "positions.png"))
    return written
