"""The IPM benchmark: its quick run reports finite figures; the Pareto front and the
numDisparities scaling on their own."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

from benchmark.ipm import TARGET_OVERHEAD, best_ms, pareto_front, scaled_disparities


def _row(ms: float, mae: float | None, coverage: float = 0.8, name: str = "") -> dict:
    return {
        "resolution": "640x360",
        "mode": name,
        "num_disparities": 32,
        "block_size": 3,
        "ms": ms,
        "mae_m": mae,
        "coverage": coverage,
    }


def test_pareto_front_keeps_the_undominated_covered_rows() -> None:
    rows = [
        _row(10.0, 0.05, name="fast"),
        _row(20.0, 0.02, name="accurate"),
        _row(25.0, 0.03, name="dominated"),
        _row(5.0, 0.01, coverage=0.3, name="blind"),  # best in both, but sees too little
        _row(1.0, None, name="nothing seen"),
        _row(10.0, 0.05, name="tie"),  # equal to "fast": neither dominates the other
    ]
    front = pareto_front(rows, 0.6)
    assert [r["mode"] for r in front] == ["fast", "tie", "accurate"]


def test_num_disparities_scale_with_the_width_to_multiples_of_16() -> None:
    assert [scaled_disparities(n, 1280) for n in (32, 64, 128)] == [32, 64, 128]
    assert [scaled_disparities(n, 960) for n in (32, 64, 128)] == [32, 48, 96]
    assert [scaled_disparities(n, 640) for n in (32, 64, 128)] == [16, 32, 64]


def test_best_ms_warms_each_call_up_then_alternates_them() -> None:
    calls: list[str] = []
    ms = best_ms([lambda: calls.append("a"), lambda: calls.append("b")], repeats=2)
    assert calls == ["a", "b", "a", "b", "a", "b"]
    assert len(ms) == 2
    assert all(math.isfinite(m) and m >= 0.0 for m in ms)


def test_ipm_benchmark_quick(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", "ipm", "--quick", "--json", "--plot-dir", tmp_path],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    for key in ("ms", "mae_m", "coverage"):
        assert math.isfinite(figures["default"][key]), key
    assert figures["default"]["ms"] > 0
    assert 0.0 <= figures["default"]["coverage"] <= 1.0
    for key in ("overhead_vs_raw_sgbm_window", "overhead_vs_raw_sgbm"):
        assert math.isfinite(figures[key]), key
        assert figures[key] > 0, key
    assert figures["target_overhead_vs_raw_sgbm_window"] == TARGET_OVERHEAD
    for row in figures["settings"]:
        # SGBM's window holds the cart opening and lies inside the frame.
        assert 0.0 < row["window_share"] <= 1.0
        assert all(0.0 < share <= 1.0 for share in row["window_share_per_frame"])
        assert math.isfinite(row["ms_raw_sgbm_window"])
    assert len(figures["pareto"]) > 0
    for row in figures["pareto"]:
        assert all(math.isfinite(row[k]) for k in ("ms", "mae_m", "coverage"))
    assert (tmp_path / "ipm_pareto.png").stat().st_size > 0
