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


def test_loop_benchmark_quick() -> None:
    from scenes import load_scenario

    figures = quick_json("loop")
    camera = load_scenario("scenario_a").camera("ipm")
    assert figures["shot_noise"] == camera.imaging.noise.shot_noise
    assert figures["rtf_stereo_fusion_720p"] > 0
    for key in ("rtf_stereo_fusion_720p", "rtf_ground_truth"):
        runs = figures[f"{key}_runs"]
        assert figures[key] == max(runs), key
        assert min(runs) <= figures[f"{key}_median"] <= max(runs), key
    assert figures["rtf_ground_truth"] > figures["rtf_stereo_fusion_720p"]
    # stereo+fusion and stereo find the cart themselves: the runs carry tracking figures
    for key in ("tracking", "field_tracking", "field_camera_only_tracking"):
        assert 0.0 <= figures[key]["tracking_share"] <= 1.0, key
    assert figures["tracking_wall_ratio"] > 0
    assert set(figures["stereo_ms_per_tick"]) == {
        "sensors",
        "perception",
        "fusion_and_control",
        "plant",
    }
    assert set(figures["rtf_peers"]) == {
        "default",
        "full_frames",
        "sensed_after_control",
        "full_frames_sensed_after_control",
    }
    assert all(rtf > 0 for rtf in figures["rtf_peers"].values())


def test_all_runs_every_registered_benchmark_into_one_results_file(
    tmp_path, monkeypatch, capsys
) -> None:
    """`all` with the registry cut to one benchmark: its section is written and the JSON
    line holds its figures under its name."""
    import benchmark.__main__ as bm

    monkeypatch.setattr(bm, "BENCHMARKS", {"lidar": bm.BENCHMARKS["lidar"]})
    results = tmp_path / "RESULTS.md"
    assert bm.main(["all", "--quick", "--json", "--results", str(results)]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(doc) == {"lidar"}
    assert doc["lidar"]["points_per_s_best"] > 0
    assert "## lidar" in results.read_text(encoding="utf-8")
