"""Quick runs of the LiDAR and camera benchmarks: they run and report finite figures."""

from __future__ import annotations

import json
import math
import subprocess
import sys


def quick_json(name: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", name, "--quick", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_lidar_benchmark_quick() -> None:
    figures = quick_json("lidar")
    assert math.isfinite(figures["points_per_s_best"])
    assert figures["points_per_s_best"] > 0
    names = {m["name"] for m in figures["methods"]}
    assert any(n.startswith("raycast") for n in names)
    for method in figures["methods"]:
        for key in ("points_per_s", "median_err_m", "p95_err_m"):
            assert math.isfinite(method[key]), (method["name"], key)


def test_camera_benchmark_quick() -> None:
    figures = quick_json("camera")
    for row in figures["resolutions"]:
        assert all(math.isfinite(v) for k, v in row.items() if k.startswith("ms_"))
