"""The render benchmark's quick run: it runs end to end and reports finite figures."""

from __future__ import annotations

import json
import math
import subprocess
import sys


def test_render_benchmark_quick_json() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", "render", "--quick", "--no-peer", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    for key in ("ms_720p_rgb_depth_labels", "depth_median_diff_mm", "rss_growth_mb_2000_frames"):
        assert math.isfinite(figures[key]), key
    assert figures["ratio_vs_pyrender_720p"] is None  # no peer in this run
    # The rasterizer and the raycaster see the same depth to well under a millimetre.
    assert figures["depth_median_diff_mm"] < 1.0
    row = figures["resolutions"][0]
    assert row["resolution"] == "1280x720"
    assert all(math.isfinite(v) for k, v in row.items() if k.startswith("ms_"))
