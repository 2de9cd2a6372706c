"""The dataset benchmark: its ratios against hand-computed values, and a quick run that
yields the figures it promises and the same bytes from every executor."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from benchmark.dataset import ratios


def test_ratios_match_hand_computed_values() -> None:
    # 1 worker 1.25 frames/s, 2 workers 2.0: twice 1.25 would be 2.5, so 2.0 / 2.5 = 0.8.
    # Ray 1.5 against the pool's 2.0 is 0.75; the pool's 2.0 against 3.2 from two
    # independent processes is 0.625. Each expected value differs from what a swapped
    # operand, a missing factor 2 or a swapped key would give.
    got = ratios(
        {"fps_1_worker": 1.25, "fps_2_workers": 2.0, "fps_2_ray": 1.5, "fps_2_processes": 3.2}
    )
    assert got == {
        "scaling_efficiency": pytest.approx(0.8, rel=1e-12),
        "ray_vs_local": pytest.approx(0.75, rel=1e-12),
        "pool_vs_processes": pytest.approx(0.625, rel=1e-12),
    }


def test_perfect_scaling_is_one() -> None:
    got = ratios(
        {"fps_1_worker": 3.0, "fps_2_workers": 6.0, "fps_2_ray": 6.0, "fps_2_processes": 6.0}
    )
    assert got == {"scaling_efficiency": 1.0, "ray_vs_local": 1.0, "pool_vs_processes": 1.0}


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
    for key in (
        "fps_1_worker",
        "fps_2_workers",
        "fps_2_ray",
        "fps_2_processes",
        "scaling_efficiency",
        "ray_vs_local",
        "pool_vs_processes",
    ):
        assert math.isfinite(figures[key]), key
        assert figures[key] > 0.0, key
    assert figures["identical_bytes"] is True
    section = results.read_text(encoding="utf-8")
    assert "## dataset" in section
    assert "python -m benchmark dataset --quick" in section
    row = f"| scaling efficiency fps_2 / (2 · fps_1) | {figures['scaling_efficiency']:.3f} |"
    assert row in " ".join(section.split()), "the section's figure is not the JSON figure"
