"""pyrender on OSMesa as the rendering peer, run in its own process.

``python -m benchmark.render_peer SCENE.npz N`` loads the meshes, camera and sun written
by :func:`write_peer_scene`, renders N colour+depth frames with pyrender (and N with its
directional shadows) and prints one JSON line of timings. A separate process keeps
pyrender's OSMesa context apart from ours. pyrender 0.1.45 pins PyOpenGL 3.1.0 and still
uses ``np.infty`` (removed in NumPy 2), so it is installed with ``--no-deps`` beside
PyOpenGL 3.1.10 and given that alias here; nothing else in the project imports it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: What the benchmark installs when pyrender is missing (pyrender's own pins clash).
PYRENDER_PACKAGES = ("pyrender==0.1.45", "freetype-py", "imageio", "networkx", "pyglet<2", "six")

#: OpenCV optical frame → OpenGL camera frame (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def ensure_pyrender() -> None:
    """Install pyrender (without its clashing pins) into this interpreter if missing."""
    try:
        import pyrender  # noqa: F401
    except ImportError:
        subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", *PYRENDER_PACKAGES],
            check=True,
        )


def write_peer_scene(path: Path, scene, camera, world) -> None:  # type: ignore[no-untyped-def]
    """Write the meshes (with their albedo), the camera and the sun of a scene to ``path``."""
    from render.geometry import MATERIALS

    arrays: dict[str, Any] = {
        "K": np.asarray(camera.K, dtype=np.float64),
        "size": np.array([camera.width, camera.height]),
        "T_world_cam": np.asarray(camera.T_world_cam, dtype=np.float64),
        "sun_dir": world.lighting.sun_direction_world(),
        "sun_radiance": np.array([world.lighting.sun_radiance]),
        "n_parts": np.array([len(scene.parts)]),
    }
    for k, part in enumerate(scene.parts):
        arrays[f"v{k}"] = part.vertices
        arrays[f"f{k}"] = part.faces
        arrays[f"n{k}"] = part.normals
        arrays[f"a{k}"] = np.array(MATERIALS[part.material].albedo)
    np.savez(path, **arrays)


def _sun_pose(direction: np.ndarray) -> np.ndarray:
    """A pose whose −z axis points along the light (from the sun toward the scene)."""
    z = direction / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
    return pose


def main(argv: list[str]) -> int:
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    setattr(np, "infty", np.inf)  # noqa: B010  # pyrender 0.1.45 predates NumPy 2
    import pyrender
    import trimesh

    data = np.load(argv[0])
    frames = int(argv[1])
    scene = pyrender.Scene(ambient_light=np.full(3, 0.25), bg_color=np.zeros(4))
    for k in range(int(data["n_parts"][0])):
        mesh = trimesh.Trimesh(
            vertices=data[f"v{k}"],
            faces=data[f"f{k}"],
            vertex_normals=data[f"n{k}"],
            process=False,
        )
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[*data[f"a{k}"], 1.0], metallicFactor=0.0, roughnessFactor=0.8
        )
        scene.add(pyrender.Mesh.from_trimesh(mesh, material=material, smooth=True))
    K = data["K"]
    width, height = (int(v) for v in data["size"])
    camera = pyrender.IntrinsicsCamera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], znear=0.05, zfar=2000.0)
    scene.add(camera, pose=data["T_world_cam"] @ _CV_TO_GL)
    light = pyrender.DirectionalLight(intensity=3.0 * float(data["sun_radiance"][0]))
    scene.add(light, pose=_sun_pose(data["sun_dir"]))
    renderer = pyrender.OffscreenRenderer(width, height)
    result: dict[str, float] = {}
    for name, flags in (
        ("rgb_depth", pyrender.RenderFlags.NONE),
        ("rgb_depth_shadows", pyrender.RenderFlags.SHADOWS_DIRECTIONAL),
    ):
        renderer.render(scene, flags=flags)  # warm-up: uploads and shader compiles
        start = time.perf_counter()
        for _ in range(frames):
            _colour, depth = renderer.render(scene, flags=flags)
        result[f"ms_{name}"] = 1000.0 * (time.perf_counter() - start) / frames
    result["depth_valid_share"] = float(np.mean(depth > 0))
    renderer.delete()
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
