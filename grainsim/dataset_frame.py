"""One dataset frame: what a worker renders and writes for frame k of a
:class:`DatasetJob` (the files are listed in :mod:`grainsim.dataset_format`), with writers
whose bytes depend only on the data (PNG without time chunks, ``.npz`` with fixed member
times, PCD). :func:`render_frame` is the picklable unit of work the executors map.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grainsim.dataset_format import (
    CAMERA_FILE_SUFFIXES,
    DATASET_FORMAT,
    DATASET_VERSION,
    DEFAULT_LIDAR_METHOD,
    FRAME_RECORD,
    HEIGHTMAP_ARRAYS,
    HEIGHTMAP_FILE,
    LIDAR_FIELDS,
    NO_IMPACT_CELL,
    camera_file,
    frame_dir,
    frame_path,
    geometry_record,
    kitti_uint16,
    label_palette,
    lidar_file,
    pose_key,
)
from grainsim.randomize import FrameDraw, PresetTable, RandomizeSpec, apply, draw
from scenes import InitialFill, Scenario, Timeline, WorldState
from scenes.constants import BUSHEL_M3

if TYPE_CHECKING:
    from render import DepthRenderer, Rasterizer, Raycaster
    from scenes.world import LidarMountSpec
    from sensors.lidar import Lidar

#: Fixed zip member time of ``.npz`` files (the zip format's earliest), for stable bytes.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class DatasetJob:
    """Everything a worker needs to make any frame (picklable).

    ``threads``: threads per worker for the software rasterizer and the raycaster
    (0 = the libraries' defaults).
    """

    scenario: Scenario
    randomize: RandomizeSpec
    presets: PresetTable
    frames: int
    sensors: tuple[str, ...]
    out: str
    lidar_method: str = DEFAULT_LIDAR_METHOD
    threads: int = 0

    def record(self) -> dict[str, Any]:
        """``dataset.json``: what identifies the dataset (not where or how it was made)."""
        scenario = dataclasses.replace(self.scenario, source="")
        return {
            "format": DATASET_FORMAT,
            "version": DATASET_VERSION,
            "scenario": self.scenario.name,
            "scenario_sha256": hashlib.sha256(repr(scenario).encode()).hexdigest(),
            "seed": self.scenario.seed,
            "duration_s": self.scenario.duration_s,
            "frames": self.frames,
            "sensors": list(self.sensors),
            "cameras": [c.name for c in stereo_cameras(self.scenario)]
            if "stereo" in self.sensors
            else [],
            "lidars": [li.name for li in self.scenario.lidars] if "lidar" in self.sensors else [],
            "lidar_method": self.lidar_method,
            "randomize": self.randomize.to_dict(),
            **geometry_record(
                [self.scenario.cart, *self.presets.cart.values()],
                stereo_cameras(self.scenario) if "stereo" in self.sensors else [],
                list(self.scenario.lidars) if "lidar" in self.sensors else [],
            ),
        }


def stereo_cameras(scenario: Scenario) -> list[Any]:
    """The scenario's stereo cameras (``baseline_m`` > 0)."""
    return [c for c in scenario.cameras if c.baseline_m > 0.0]


# -- writers (deterministic bytes) ------------------------------------------------------------


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """An ``.npz`` (``numpy.load`` reads it) whose bytes depend only on ``arrays``:
    numpy's own writer stamps every member with the current time."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asarray(array), allow_pickle=False)
    return path


def write_png(path: Path, image: np.ndarray) -> Path:
    """uint8 (H, W, 3) as RGB, uint8 (H, W) as 8-bit grey (label ids: pixel value = id) or
    uint16 (H, W) as 16-bit grey PNG; any other array is refused."""
    from PIL import Image

    a = np.asarray(image)
    if a.dtype == np.uint16 and a.ndim == 2:
        import cv2

        if not cv2.imwrite(str(path), a):
            raise OSError(f"cannot write {path}")
        return path
    if a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3:
        Image.fromarray(a, mode="RGB").save(path, optimize=False)
        return path
    if a.dtype == np.uint8 and a.ndim == 2:
        Image.fromarray(a, mode="L").save(path, optimize=False)
        return path
    raise ValueError(
        f"{path.name}: PNG image must be uint8 (H, W, 3), uint8 (H, W) or uint16 (H, W), "
        f"got {a.dtype} {a.shape}"
    )


# -- one frame (runs in a worker) -------------------------------------------------------------


@dataclass
class _WorkerState:
    raster: Rasterizer | None = None
    raycaster: Raycaster | None = None
    timelines: dict[Any, Timeline] = dataclasses.field(default_factory=dict)
    floors: dict[Any, np.ndarray] = dataclasses.field(default_factory=dict)
    lidars: dict[LidarMountSpec, Lidar] = dataclasses.field(default_factory=dict)


_STATE = _WorkerState()
#: Timelines a worker keeps (one per distinct vehicle / initial-fill draw).
_TIMELINE_CACHE = 4
#: LiDARs a worker keeps, by their scenario entry (chosen: a scenario has one or two; a
#: LiDAR keeps its beam directions and depth views, ~9 ms to make at 64 × 1024 beams).
_LIDAR_CACHE = 4


def worker_init(threads: int) -> None:
    """Pin a worker to ``threads`` threads (0: leave the libraries' defaults); run before
    the process's OpenGL context exists. Mesa's llvmpipe counts ``LP_NUM_THREADS`` helper
    threads besides the caller, 0 meaning it rasterizes on the calling thread, so one
    thread is ``LP_NUM_THREADS=0``. Numba's parallel loops are limited at run time
    (``numba.set_num_threads``; their rows are independent: the bytes do not depend on
    it), not through ``NUMBA_NUM_THREADS``: numba refuses a change of that variable once
    its threads run, as they do in a reused worker process."""
    if threads > 0:
        os.environ["LP_NUM_THREADS"] = str(threads if threads > 1 else 0)
        os.environ["OMP_NUM_THREADS"] = str(threads)
        import numba

        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        numba.set_num_threads(min(threads, most))


def frame_time_s(scenario: Scenario, frames: int, index: int, fraction: float) -> float:
    """Time of frame ``index``: ``fraction`` of the way through its slot, s."""
    t = scenario.duration_s * (index + fraction) / frames
    return float(min(t, scenario.duration_s))


def _world(frame_scenario: Scenario, t_s: float, drawn: FrameDraw) -> WorldState:
    s = frame_scenario
    key = (
        s.cart,
        s.combine,
        s.tractor,
        s.grain,
        s.initial_fill,
        s.fill,
        s.unload,
        s.duration_s,
        s.ground_speed_mps,
        s.source,
    )
    timeline = _STATE.timelines.pop(key, None) or Timeline(s)
    _STATE.timelines[key] = timeline
    while len(_STATE.timelines) > _TIMELINE_CACHE:
        _STATE.timelines.pop(next(iter(_STATE.timelines)))
    world = timeline.world_at(t_s)
    return dataclasses.replace(world, lighting=s.lighting, dust=s.dust, seed=drawn.world_seed)


def _base_dir(s: Scenario) -> Path | None:
    """The folder the scenario's relative mesh paths resolve against (None: the current
    directory)."""
    return Path(s.source).parent if s.source else None


def _lidar(mount: LidarMountSpec) -> Lidar:
    """The LiDAR of a scenario's ``lidars:`` entry, kept by the worker (it holds no state
    a scan changes, only its beams and depth views)."""
    from sensors.lidar import Lidar

    lidar = _STATE.lidars.pop(mount, None) or Lidar.from_mount_spec(mount)
    _STATE.lidars[mount] = lidar
    while len(_STATE.lidars) > _LIDAR_CACHE:
        _STATE.lidars.pop(next(iter(_STATE.lidars)))
    return lidar


def _pose_list(T: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(T, dtype=np.float64).ravel()]


def render_frame(job: DatasetJob, index: int) -> dict[str, Any]:
    """Make frame ``index`` and move it into place; return its manifest row (read back
    when the frame is already complete)."""
    final = frame_dir(job.out, index)
    if (final / FRAME_RECORD).is_file():
        return json.loads((final / FRAME_RECORD).read_text(encoding="utf-8"))
    from render.meshes import shared_parts
    from sensors.capture import frame_rng

    r_draw = frame_rng(job.scenario.seed, index).spawn(3)[0]
    drawn = draw(job.randomize, job.scenario, job.presets, r_draw)
    s = apply(job.randomize, job.scenario, job.presets, drawn)
    world = _world(s, frame_time_s(s, job.frames, index, drawn.time_fraction), drawn)

    tmp = Path(tempfile.mkdtemp(prefix=f".{index:06d}-", dir=final.parent))
    tmp.chmod(0o755)  # mkdtemp makes it private; the frame folder is not
    try:
        # One build of the frame's parts for every sensor: the LiDAR's scene and the
        # stereo capture's are made from it.
        with shared_parts(world, base_dir=_base_dir(s)):
            row = _write_frame(job, index, s, world, drawn, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        os.replace(tmp, final)
    except OSError:
        if not (final / FRAME_RECORD).is_file():
            raise
        shutil.rmtree(tmp, ignore_errors=True)  # another worker finished it first
    return row


def _write_frame(
    job: DatasetJob, index: int, s: Scenario, world: WorldState, drawn: FrameDraw, tmp: Path
) -> dict[str, Any]:
    """Render what ``job.sensors`` need and write every file of the frame into ``tmp``;
    return the manifest row (also written there as ``frame.json``)."""
    from ipm_eval.perception.ipm_output import IPMOutput
    from render import Rasterizer, Raycaster, build_scene
    from sensors.capture import StereoCapturer, frame_rng

    _, r_stereo, r_lidar = frame_rng(job.scenario.seed, index).spawn(3)
    t_s = world.t_s
    base_dir = _base_dir(s)
    files: dict[str, str] = {}

    def rel(name: str) -> str:
        files[name] = frame_path(index, name)
        return name

    row: dict[str, Any] = {
        "index": index,
        "seed": job.scenario.seed,
        "world_seed": drawn.world_seed,
        "t_s": t_s,
        "lighting": s.lighting.kind,
        "sun_azimuth_deg": s.lighting.sun_azimuth_deg,
        "sun_elevation_deg": s.lighting.sun_elevation_deg,
        "dust_density_per_m3": s.dust.density_per_m3,
        "lens_dirt_count": s.cameras[0].imaging.dust.count if s.cameras else 0,
        "rain_count": s.cameras[0].imaging.rain.count if s.cameras else 0,
        "cart": s.cart.name,
        "combine": s.combine.name,
        "initial_fill_m": s.initial_fill.level_m if s.initial_fill.kind == "level" else 0.0,
        "auger_on": world.auger_on,
        "flow_m3s": world.flow_m3s,
        "fill_volume_m3": world.grain.volume_m3(base_z=_floor_z(s)),
        pose_key("combine"): _pose_list(world.T_world_combine),
        pose_key("tractor"): _pose_list(world.T_world_tractor),
        pose_key("cart"): _pose_list(world.T_world_cart),
    }
    row["fill_volume_bu"] = row["fill_volume_m3"] / BUSHEL_M3
    ipm = IPMOutput.from_heightmap(world.grain, world.cart, "active", t_s, world.impact_xy_m)
    impact = NO_IMPACT_CELL if ipm.impact_cell is None else ipm.impact_cell
    heightmap = (
        world.grain.z.astype(np.float32),
        world.grain.valid,
        np.array(world.grain.origin_xy_m, dtype=np.float64),
        np.array(world.grain.cell_xy_m, dtype=np.float64),
        ipm.heights_m.astype(np.float32),
        np.array(impact, dtype=np.int32),
    )
    write_npz(tmp / rel(HEIGHTMAP_FILE), dict(zip(HEIGHTMAP_ARRAYS, heightmap, strict=True)))
    lidar_poses: dict[str, np.ndarray] = {}
    if "lidar" in job.sensors:
        from grainsim.pcd import write_pcd

        for k, mount in enumerate(s.lidars):
            lidar = _lidar(mount)
            T_world_lidar = lidar.pose(world)
            lidar_poses[mount.name] = T_world_lidar
            scene = build_scene(world, lidar.virtual_cameras(world), base_dir=base_dir)
            renderer: DepthRenderer
            if job.lidar_method == "raycast":
                if _STATE.raycaster is None:
                    _STATE.raycaster = Raycaster(nthreads=job.threads)
                renderer = _STATE.raycaster
            else:
                if _STATE.raster is None:
                    _STATE.raster = Rasterizer()
                renderer = _STATE.raster
            rng = r_lidar.spawn(1)[0] if k else r_lidar
            cloud = lidar.scan(world, rng=rng, scene=scene, renderer=renderer)
            v = cloud.valid
            fields = (
                cloud.xyz[v, 0],
                cloud.xyz[v, 1],
                cloud.xyz[v, 2],
                cloud.range_m[v],
                cloud.azimuth_rad[v],
                cloud.elevation_rad[v],
                cloud.ring[v],
                cloud.label[v],
            )
            write_pcd(
                tmp / rel(lidar_file(mount.name)), dict(zip(LIDAR_FIELDS, fields, strict=True))
            )
            row[pose_key(mount.name)] = _pose_list(T_world_lidar)
            row[f"{mount.name}_points"] = int(v.sum())
    if "stereo" in job.sensors:
        if _STATE.raster is None:
            _STATE.raster = Rasterizer()
        first_lidar = next(iter(lidar_poses.values()), None)
        for k, cam in enumerate(stereo_cameras(s)):
            capturer = StereoCapturer(cam, base_dir=base_dir, raster=_STATE.raster)
            rng = r_stereo.spawn(1)[0] if k else r_stereo
            cap = capturer.capture(world, rng, truth=("depth", "labels", "disparity"))
            name = cam.name
            assert cap.depth_left_m is not None
            assert cap.disparity_px is not None
            assert cap.labels_left is not None
            path = {x: tmp / rel(camera_file(name, x)) for x in CAMERA_FILE_SUFFIXES}
            write_png(path["left.png"], cap.left)
            write_png(path["right.png"], cap.right)
            np.save(path["depth.npy"], cap.depth_left_m.astype(np.float32))
            write_png(path["depth.png"], kitti_uint16(cap.depth_left_m))
            write_png(path["disparity.png"], kitti_uint16(cap.disparity_px))
            write_png(path["labels.png"], cap.labels_left.astype(np.uint8))
            write_png(path["labels_colour.png"], label_palette()[cap.labels_left])
            path["calib.json"].write_text(cap.rig.to_json() + "\n", encoding="utf-8")
            T_left_velo = None if first_lidar is None else cap.rig.left.T_cam_world @ first_lidar
            path["calib.txt"].write_text(cap.rig.kitti_calib_text(T_left_velo), encoding="utf-8")
            row[pose_key(f"{name}_left")] = _pose_list(cap.rig.left.T_world_cam)
            row[f"{name}_exposure_s"] = float(cap.exposure_s[0])
    row["files"] = dict(sorted(files.items()))
    (tmp / FRAME_RECORD).write_text(
        json.dumps(row, indent=1, sort_keys=True) + "\n", encoding="utf-8"
    )
    return row


def _floor_z(s: Scenario) -> np.ndarray:
    """(nx, ny) float32 cart floor under the heightmap, m (grain is measured above it)."""
    key = (s.cart, s.grain, s.combine, s.fill.cell_m)
    floor = _STATE.floors.get(key)
    if floor is None:
        floor = np.asarray(dataclasses.replace(s, initial_fill=InitialFill()).fill_model().floor.z)
        _STATE.floors[key] = floor
    return floor
