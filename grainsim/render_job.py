"""``grainsim render``: what one of a scenario's cameras sees at one time."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grainsim.errors import InputError
from scenes import Scenario
from scenes.world import CameraSpec, WorldState
from sensors.camera import PinholeCamera


@dataclass(frozen=True)
class RenderRequest:
    """A validated render request: the camera spec and the time."""

    scenario: Scenario
    camera: CameraSpec
    t_s: float


def make_request(scenario: Scenario, camera_name: str | None, t_s: float) -> RenderRequest:
    """Check the camera name (:class:`scenes.ScenarioError`) and the time
    (:class:`grainsim.errors.InputError`) before anything is computed or written."""
    camera = scenario.camera(camera_name)
    if not (math.isfinite(t_s) and 0.0 <= t_s <= scenario.duration_s):
        raise InputError(
            "t_s", f" {t_s!r}: must be within the scenario's [0, {scenario.duration_s:g}] s"
        )
    return RenderRequest(scenario, camera, t_s)


def camera_in_world(spec: CameraSpec, world: WorldState) -> PinholeCamera:
    """The pinhole camera of ``spec`` at its mount's pose in ``world``."""
    return PinholeCamera.from_spec(spec, world)


def render_still(request: RenderRequest) -> tuple[PinholeCamera, dict[str, np.ndarray]]:
    """Render colour, depth and labels of the request's camera."""
    from render.meshes import build_scene
    from render.raster import Rasterizer

    world = request.scenario.world_at(request.t_s)
    camera = camera_in_world(request.camera, world)
    base = Path(request.scenario.source).parent if request.scenario.source else None
    scene = build_scene(world, [camera], base_dir=base)
    images = Rasterizer().render(world, camera, ("rgb", "depth", "labels"), scene=scene)
    return camera, images


def write_still(out_dir: Path, name: str, images: dict[str, np.ndarray]) -> list[Path]:
    """Write ``<name>_<suffix>`` for each of
    :data:`grainsim.dataset_format.RENDER_FILE_SUFFIXES` into ``out_dir``: the sRGB image,
    depth as float32 ``.npy`` and KITTI uint16 ``.png`` (as a dataset's), its false-colour
    picture, the label ids as 8-bit grey PNG (as a dataset's), their colour picture and
    the legend; return the paths in that order."""
    from grainsim.images import write_depth_png, write_label_png, write_srgb_png

    out_dir.mkdir(parents=True, exist_ok=True)
    written = [write_srgb_png(out_dir / f"{name}_rgb.png", images["rgb"])]
    depth_npy = out_dir / f"{name}_depth.npy"
    np.save(depth_npy, images["depth"].astype(np.float32))
    written += [depth_npy, *write_depth_png(out_dir / f"{name}_depth.png", images["depth"])]
    written += list(write_label_png(out_dir / f"{name}_labels.png", images["labels"]))
    return written
