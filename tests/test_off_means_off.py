"""Off means off: with terrain, articulation, vibration, motion blur and rising dust all
off (every scenario that does not name them), renders, LiDAR scans and dataset frames are
byte-identical to what the simulator produced before the field world existed.

The digests were taken with the same calls at the release before the field world; a
change to them is a change to every dataset made with the clean presets.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import scenes
from sensors.capture import StereoCapturer, frame_rng

SCENARIO = """\
extends: scenario_a
name: offmeansoff
duration_s: 20.0
lighting: dusk_dust
dust: {density_per_m3: 300.0}
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 96
    height_px: 64
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
      dust: {count: 40}
"""

#: sha256 of the capture's images, depth, labels and disparity, and of the LiDAR scan.
CAPTURE_DIGEST = "633c9ba024275f3224eb2efc0841bc4a015d7279d91ab902880292609343ef73"
#: sha256 over every file of a two-frame dataset but its card (name and bytes, the JSON
#: keys of ``_NOT_COMPARED`` aside).
DATASET_DIGEST = "55d14c310e91b55a08350869d23e3aae27f0a8f4bdf5a67b282f98285ec478d6"


def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def capture_digest(path: Path) -> str:
    s = scenes.load_scenario(path)
    world = scenes.Timeline(s).world_at(12.0)
    cap = StereoCapturer(s.camera("ipm")).capture(
        world, frame_rng(s.seed, 3), truth=("depth", "labels", "disparity")
    )
    from render.raycast import Raycaster
    from sensors.lidar import Lidar

    lidar = Lidar.from_mount_spec(s.lidars[0])
    cloud = lidar.scan(world, "raycast", rng=frame_rng(s.seed, 4), raycaster=Raycaster())
    layers = [cap.left, cap.right, cap.depth_left_m, cap.labels_left, cap.disparity_px]
    return _digest([*layers, cloud.xyz, cloud.valid])


def dataset_digest(path: Path, out: Path) -> str:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "grainsim",
            "dataset",
            str(path),
            "--frames",
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        check=True,
        capture_output=True,
    )
    h = hashlib.sha256()
    # The dataset card names the command line and the date; every other file is data.
    for f in sorted(p for p in out.rglob("*") if p.is_file() and p.name != "README.md"):
        data = f.read_bytes()
        if f.suffix == ".json":
            doc = json.loads(data)
            if f.name == "dataset.json":
                doc = {k: v for k, v in doc.items() if k not in _DESCRIBED_SINCE}
            data = json.dumps(_comparable(doc), sort_keys=True).encode()
        h.update(str(f.relative_to(out)).encode())
        h.update(data)
    return h.hexdigest()


#: JSON keys left out of the comparison: timings, and the digest of the resolved scenario
#: (which hashes every scenario field, so it changes whenever a field is added, even one
#: whose default changes nothing).
_NOT_COMPARED = ("wall", "created", "elapsed", "version", "scenario_sha256")
#: Top-level keys of ``dataset.json`` added since the digest was taken: descriptions of
#: the carts' geometry and the sensors' noise, derived from the scenario (no frame data).
_DESCRIBED_SINCE = ("carts", "noise")


def _comparable(doc: object) -> object:
    if isinstance(doc, dict):
        return {
            k: _comparable(v)
            for k, v in doc.items()
            if not any(word in k for word in _NOT_COMPARED)
        }
    if isinstance(doc, list):
        return [_comparable(v) for v in doc]
    return doc


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("off") / "offmeansoff.yaml"
    path.write_text(SCENARIO)
    return path


def test_capture_and_scan_unchanged(scenario_file: Path) -> None:
    assert capture_digest(scenario_file) == CAPTURE_DIGEST


@pytest.mark.slow
def test_dataset_unchanged(scenario_file: Path, tmp_path: Path) -> None:
    assert dataset_digest(scenario_file, tmp_path / "ds") == DATASET_DIGEST


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "offmeansoff.yaml"
        p.write_text(SCENARIO)
        print(capture_digest(p))
        print(dataset_digest(p, Path(d) / "ds"))
