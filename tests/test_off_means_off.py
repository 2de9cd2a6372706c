"""Off means off: with terrain, articulation, vibration, motion blur and rising dust all
off (every scenario that does not name them), renders, LiDAR scans and dataset frames are
byte-identical to what the simulator produced before the field world existed.

The digests were taken with the same calls at the release before the field world; a
change to them is a change to every dataset made with the clean presets. The dataset's
digest hashes what the files hold, not how they are coded: the decoded arrays of its PNG
files (label ids, KITTI uint16 values, RGB), the rows of its manifest and its JSON, so a
change of PNG coding that keeps the data (indexed → grey label PNG) keeps the digest, and
the pictures for viewing that show data hashed elsewhere (``*_labels_colour.png``) are
left out.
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
#: sha256 over every data file of a two-frame dataset but its card (name and content as
#: :func:`_content` decodes it, the JSON keys of ``_NOT_COMPARED`` aside). Taken from the
#: same dataset whose byte digest was the release's,
#: 55d14c310e91b55a08350869d23e3aae27f0a8f4bdf5a67b282f98285ec478d6.
DATASET_DIGEST = "3f5043cc038e69c4c55a1c0c0ec57376a34782e9a592a182e15f582f118866d5"
#: File name endings of pictures made from data the digest hashes in another file.
_PICTURES = ("_labels_colour.png",)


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
    return content_digest(out)


def content_digest(out: Path) -> str:
    """sha256 over the data files of the dataset folder ``out``, by path, of what each
    holds (:func:`_content`)."""
    h = hashlib.sha256()
    # The dataset card names the command line and the date; every other file is data.
    files = (p for p in out.rglob("*") if p.is_file() and p.name != "README.md")
    for f in sorted(p for p in files if not p.name.endswith(_PICTURES)):
        h.update(str(f.relative_to(out)).encode())
        h.update(_content(f))
    return h.hexdigest()


def _content(f: Path) -> bytes:
    """What file ``f`` holds, independent of how it is coded: a PNG's decoded array (label
    ids, 16-bit values or RGB) with its dtype and shape, the manifest's rows and a JSON
    file's document as sorted JSON (file lists without the pictures), other files' bytes."""
    if f.suffix == ".png":
        from PIL import Image

        with Image.open(f) as image:
            a = np.asarray(image)
        if a.dtype.kind != "u":  # 16-bit grey: PIL's modes vary by version
            import cv2

            a = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        return str((a.dtype.str, a.shape)).encode() + np.ascontiguousarray(a).tobytes()
    if f.suffix == ".parquet":
        import pyarrow.parquet as pq

        rows = pq.read_table(f).to_pylist()
        doc: object = [{k: v for k, v in r.items() if not k.endswith(_PICTURES)} for r in rows]
        return json.dumps(_comparable(doc), sort_keys=True).encode()
    if f.suffix == ".json":
        doc = json.loads(f.read_bytes())
        if f.name == "dataset.json":
            doc = {k: v for k, v in doc.items() if k not in _DESCRIBED_SINCE}
        if f.name == "frame.json":
            doc["files"] = {k: v for k, v in doc["files"].items() if not k.endswith(_PICTURES)}
        return json.dumps(_comparable(doc), sort_keys=True).encode()
    return f.read_bytes()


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
