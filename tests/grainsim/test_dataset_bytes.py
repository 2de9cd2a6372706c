"""A dataset's data do not depend on how its frames were made: the pinned digests were
taken before the frames' scenes were shared between sensors (one build of a frame's parts
for the LiDAR and the stereo capture, ``render.meshes.shared_parts``), and the frames are
the same on 1 worker, 2 workers and Ray, byte for byte.

The pinned digests hash what each file holds: the decoded pixels of a PNG (so that how a
PNG is compressed, or whether labels are stored as palette indices or grey ids, is the
writer's business), ``frame.json`` without its file list, and the bytes of every other
data file (``.npy``, ``.npz``, PCD, calibration). Files added since (such as a colour
picture of the labels) are not hashed. The scenarios draw cart and combine presets per
frame (the mesh cache's hits and misses) and, in the field world, ride terrain with a
swinging cart, a shaking auger and rising dust; there motion blur and the dirt the dust
leaves on the lens are off, being image formation after the render that these digests do
not follow (``tests/render/test_shared_parts.py`` holds a blurred capture on a shared
build to the same capture on a build of its own).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import main

SCENARIO = """\
extends: scenario_a
name: bytes_pinned
duration_s: 20.0
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 96
    height_px: 64
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
lidars:
  - name: benchmark
    preset: velodyne_vlp16
    mount: {kind: cart, xyz_m: [0.0, -1.65, 2.82], yaw_deg: 90.0, pitch_deg: 65.0}
"""
FIELD_SCENARIO = """\
extends: field_dust
name: bytes_field
duration_s: 20.0
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 96
    height_px: 64
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
      motion_blur: {method: "off"}
rising_dust: {lens_dirt_per_dose: 0.0}
lidars:
  - name: benchmark
    preset: velodyne_vlp16
    mount: {kind: cart, xyz_m: [0.0, -1.65, 2.82], yaw_deg: 90.0, pitch_deg: 65.0}
"""
RANDOMIZE = """\
lighting: {presets: [day, dusk_dust, overcast_rain, night], sun_azimuth_deg: [0, 360]}
dust: {density_per_m3: [0, 2000]}
lens_dirt: {count: [0, 200]}
rain: {count: [0, 5]}
initial_fill: {level_m: [0.0, 1.0]}
camera_mount: {along_tube: 0.05, radial_deg: 3.0, pitch_deg: 1.0}
cart: [parker_1348, brandt_1020xr]
combine: [s660, s790]
"""
FRAMES = 4
FIELD_FRAMES = 2

#: Content digests (module docstring) taken before the scenes were shared: the scenario
#: drawn from RANDOMIZE, LiDAR by raycast and by depth images, and the field world.
DIGEST = "04eaff2bba816ae0fbe4ad7fa36a87aafcd908560008ccb6626b02a7cbaae6e4"
DEPTH_IMAGES_DIGEST = "2c7792dce34f14ebd926a38eecd3b3ec035430b2e407f9a48124513fef40b710"
FIELD_DIGEST = "0fd83c446fb39e3cc46c96e866230d97aa483f9d18e53e703e5363d6cc3d7903"

#: The files of a frame the digests hash, per frame folder.
HASHED = (
    "benchmark.pcd",
    "frame.json",
    "heightmap.npz",
    "ipm_calib.json",
    "ipm_calib.txt",
    "ipm_depth.npy",
    "ipm_depth.png",
    "ipm_disparity.png",
    "ipm_labels.png",
    "ipm_left.png",
    "ipm_right.png",
)


def _file_digest(path: Path) -> bytes:
    if path.suffix == ".png":
        from PIL import Image

        with Image.open(path) as image:
            a = np.asarray(image)
        return hashlib.sha256(str((a.dtype.str, a.shape)).encode() + a.tobytes()).digest()
    if path.name == "frame.json":
        doc = json.loads(path.read_text(encoding="utf-8"))
        doc.pop("files")
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).digest()
    return hashlib.sha256(path.read_bytes()).digest()


def content_digest(out: Path, frames: int) -> str:
    """sha256 over the :data:`HASHED` files of every frame (module docstring)."""
    h = hashlib.sha256()
    for k in range(frames):
        for name in HASHED:
            path = out / "frames" / f"{k:06d}" / name
            h.update(f"{k}/{name}".encode())
            h.update(_file_digest(path))
    return h.hexdigest()


def make(folder: Path, text: str, frames: int, *extra: str) -> Path:
    """Write ``text`` as a scenario and the randomisation beside it, make the dataset with
    ``extra`` flags into ``folder / "ds"`` and return that folder."""
    folder.mkdir(parents=True, exist_ok=True)
    scenario, spec = folder / "scenario.yaml", folder / "randomize.yaml"
    scenario.write_text(text, encoding="utf-8")
    spec.write_text(RANDOMIZE, encoding="utf-8")
    out = folder / "ds"
    args = ["dataset", str(scenario), "--frames", str(frames), "--out", str(out), "--quiet"]
    assert main([*args, "--randomize", str(spec), *extra]) == 0
    return out


def all_bytes(out: Path) -> dict[str, bytes]:
    """Every file but the dataset card (which names the command and the date)."""
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.name != "README.md"
    }


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make(tmp_path_factory.mktemp("w1"), SCENARIO, FRAMES)


def test_pinned_digest(one_worker: Path) -> None:
    assert content_digest(one_worker, FRAMES) == DIGEST


def test_pinned_field_digest(tmp_path: Path) -> None:
    out = make(tmp_path, FIELD_SCENARIO, FIELD_FRAMES)
    assert content_digest(out, FIELD_FRAMES) == FIELD_DIGEST


def test_pinned_depth_images_digest(tmp_path: Path) -> None:
    out = make(tmp_path, SCENARIO, FRAMES, "--lidar-method", "depth_images")
    assert content_digest(out, FRAMES) == DEPTH_IMAGES_DIGEST


@pytest.mark.slow
def test_two_workers_same_bytes(one_worker: Path, tmp_path: Path) -> None:
    assert all_bytes(make(tmp_path, SCENARIO, FRAMES, "--workers", "2")) == all_bytes(one_worker)


@pytest.mark.slow
def test_ray_same_bytes(one_worker: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the Ray backend is an optional extra")
    assert all_bytes(make(tmp_path, SCENARIO, FRAMES, "--ray", "auto")) == all_bytes(one_worker)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        print(content_digest(make(root / "a", SCENARIO, FRAMES), FRAMES))
        out = make(root / "b", SCENARIO, FRAMES, "--lidar-method", "depth_images")
        print(content_digest(out, FRAMES))
        print(content_digest(make(root / "c", FIELD_SCENARIO, FIELD_FRAMES), FIELD_FRAMES))
