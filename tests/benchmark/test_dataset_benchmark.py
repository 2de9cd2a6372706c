"""Quick run of the dataset benchmark: the figures it promises, and the same bytes from
every executor."""

from __future__ import annotations

import json
import math
import subprocess
import sys


def test_dataset_benchmark_quick(tmp_path) -> None:
    results = tmp_path / "RESULTS.md"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmark",
            "dataset",
            "--quick",
            "--json",
            "--results",
            str(results),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    for key in ("fps_1_worker", "fps_2_workers", "fps_2_ray", "scaling_efficiency"):
        assert math.isfinite(figures[key]), key
        assert figures[key] > 0.0, key
    assert figures["scaling_efficiency"] == figures["fps_2_workers"] / (2 * figures["fps_1_worker"])
    assert figures["identical_bytes"] is True
    section = results.read_text(encoding="utf-8")
    assert "## dataset" in section
    assert "python -m benchmark dataset --quick" in section
    assert "scaling efficiency" in section
