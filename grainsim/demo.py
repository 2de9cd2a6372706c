"""The quick-start demo: the grain fill model on a scenario's open-loop unload."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from scenes import Scenario, UnloadResult, simulate_unload
from scenes.constants import BUSHEL_M3
from scenes.fill_model import GrainFillModel


def run_fill_demo(scenario: Scenario) -> tuple[GrainFillModel, UnloadResult, dict[str, Any]]:
    """Simulate the scenario's unload with its fill settings; return the model (final
    state), the time series and the metrics."""
    model = scenario.fill_model()
    start = time.perf_counter()
    series = simulate_unload(
        model,
        scenario.unload,
        scenario.fill.dt_s,
        scenario.duration_s,
        boot_z_m=scenario.combine.boot_height_m,
    )
    wall = time.perf_counter() - start
    poured = float(series.poured_m3[-1]) if len(series.t_s) else 0.0
    in_cart = model.grain_volume_m3
    spilled = model.spilled_m3
    initial = (
        float(series.in_cart_m3[0] - series.poured_m3[0] + series.spilled_m3[0])
        if len(series.t_s)
        else in_cart
    )
    spilling = np.flatnonzero(series.spilled_m3 > 0.0)
    rim = model.rim_z_m
    surface = model.heightmap.z
    metrics = {
        "scenario": scenario.name,
        "cart": scenario.cart.name,
        "grain": scenario.grain.name,
        "cell_m": model.cell_m,
        "dt_s": scenario.fill.dt_s,
        "duration_s": scenario.duration_s,
        "poured_bu": poured / BUSHEL_M3,
        "in_cart_bu": in_cart / BUSHEL_M3,
        "spilled_bu": spilled / BUSHEL_M3,
        "spill_onset_s": float(series.t_s[spilling[0]]) if len(spilling) else None,
        "volume_error_rel": abs(poured - (in_cart - initial + spilled)) / poured if poured else 0.0,
        "max_height_above_rim_m": float(np.max(surface) - rim),
        "wall_s": wall,
        "realtime_factor": scenario.duration_s / wall if wall > 0 else None,
    }
    return model, series, metrics


def write_fill_demo(
    out_dir: Path, model: GrainFillModel, series: UnloadResult, metrics: dict[str, Any]
) -> list[Path]:
    """Write ``metrics.json`` and ``heightmap.png`` into ``out_dir``; return the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = out_dir / "metrics.json"
    metrics_path.write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")

    hm = model.heightmap
    x0, x1, y0, y1 = hm.extent_m()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), gridspec_kw={"width_ratios": [2.2, 1.2, 1.4]})
    image = axes[0].imshow(
        (hm.z - model.rim_z_m).T,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap="viridis",
        aspect="equal",
    )
    axes[0].set_title("grain surface relative to the rim (m)")
    axes[0].set_xlabel("cart x (m, forward)")
    axes[0].set_ylabel("cart y (m, left)")
    fig.colorbar(image, ax=axes[0], shrink=0.8)

    xs, ys = hm.cell_centres()
    i_mid = hm.shape[0] // 2
    axes[1].fill_between(ys, model.floor.z[i_mid], hm.z[i_mid], color="goldenrod", label="grain")
    axes[1].fill_between(ys, 0.0, model.floor.z[i_mid], color="grey", label="floor")
    axes[1].axhline(model.rim_z_m, color="k", ls="--", lw=1, label="rim")
    axes[1].set_title(f"cross-section at x = {xs[i_mid]:.2f} m")
    axes[1].set_xlabel("cart y (m)")
    axes[1].set_ylabel("z (m)")
    axes[1].legend(loc="lower right", fontsize=8)

    poured = np.maximum(series.poured_m3, 1e-12)
    axes[2].plot(series.t_s, 100.0 * series.spilled_m3 / poured)
    axes[2].set_title("spilled share of poured grain (%)")
    axes[2].set_xlabel("t (s)")
    fig.tight_layout()
    figure_path = out_dir / "heightmap.png"
    fig.savefig(figure_path, dpi=110)
    plt.close(fig)
    return [metrics_path, figure_path]
