"""Hostile scenario files: each is refused by ``grainsim validate`` with exit status 2 and
one line on stderr naming the file, the key, the value and what is allowed, with no
traceback, in bounded time and memory; and by ``load_scenario`` with the same one-line
:class:`ScenarioError`.

Each case writes the exact input of an issue into a temporary folder. ``validate`` runs
in a fresh interpreter whose folder is that temporary folder, under an address-space and
a CPU-time limit, so an input that hangs or allocates without bound fails the test
instead of the machine. Inputs that would hang without their limit run only there.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from grainsim.errors import EXIT_BAD_INPUT
from scenes import ScenarioError, load_scenario

#: Address space of the validating interpreter, bytes (an alias bomb of ten levels of ten
#: grows past 1.3 GB when nothing stops it; importing grainsim needs about 0.2 GB resident).
MEMORY_LIMIT_BYTES = 2 * 1024**3
#: CPU time of the validating interpreter, s (starting it and importing grainsim take
#: about 1.5 s; the inputs that would hang run for hours).
CPU_LIMIT_S = 10
#: Wall time of the validating interpreter, s (loose: other jobs share the machine).
WALL_LIMIT_S = 60


def _limit_resources() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
    resource.setrlimit(resource.RLIMIT_CPU, (CPU_LIMIT_S, CPU_LIMIT_S))


def run_validate(arg: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m grainsim validate ARG`` in ``cwd``, under the resource limits."""
    return subprocess.run(
        [sys.executable, "-m", "grainsim", "validate", arg],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=WALL_LIMIT_S,
        preexec_fn=_limit_resources,
        check=False,
    )


def write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def heightmap_scenario(
    folder: Path, z: object, origin: object = (-3.825, -1.3125), cell: object = (0.85, 0.875)
) -> Path:
    """A scenario whose initial fill is ``hm.npz`` holding these arrays (the default cart:
    Parker 1348, 8.5 m × 3.5 m, rim at 1.85 m)."""
    np.savez(folder / "hm.npz", z=np.asarray(z), origin_xy_m=origin, cell_xy_m=cell)
    return write(folder, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npz}\n")


def alias_bomb(levels: int, repeats: int, section: str = "") -> str:
    """Anchors nested ``levels`` deep, each a list of ``repeats`` aliases of the one below,
    as top-level keys or inside ``section``."""
    lines = [f"a0: &a0 [{', '.join(['1'] * repeats)}]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * repeats)}]" for i in range(1, levels)]
    if not section:
        return "".join(f"{line}\n" for line in lines)
    return f"{section}:\n" + "".join(f"  {line}\n" for line in lines)


def npy_header(shape: tuple[int, ...]) -> bytes:
    """The bytes of a version 1.0 ``.npy`` header declaring a float64 array of ``shape``."""
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}"
    header += " " * (63 - (len(header) + 10) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode("latin1")


@dataclass(frozen=True)
class Case:
    """One hostile input: ``build`` writes it under a folder and returns the scenario file;
    the message must start with ``named`` (the file that set the value; default the
    scenario file, relative to the folder) and hold every fragment, and none of
    ``absent``. ``hang``: an input that would hang or exhaust memory without its limit,
    so it is tried only under the resource limits."""

    id: str
    build: Callable[[Path], Path]
    fragments: tuple[str, ...]
    named: str | None = None
    absent: tuple[str, ...] = ()
    hang: bool = False


def _chain(folder: Path, n: int) -> Path:
    for i in range(n - 1):
        write(folder, f"chain{i}.yaml", f"extends: chain{i + 1}.yaml\n")
    write(folder, f"chain{n - 1}.yaml", "seed: 1\n")
    return folder / "chain0.yaml"


def _missing_base_beside_cwd(folder: Path) -> Path:
    # A same-named file in the working folder must not be used.
    write(folder, "missing_base.yaml", "seed: 5\n")
    return write(folder, "sub/s.yaml", "extends: missing_base.yaml\n")


def _camera_error_in_user_base(folder: Path) -> Path:
    write(folder, "base.yaml", "cameras:\n  - {name: ipm, width_px: 5}\n")
    return write(folder, "s.yaml", "extends: base.yaml\nseed: 3\n")


def _mesh_folder(folder: Path) -> Path:
    (folder / "meshes").mkdir()
    return write(folder, "s.yaml", "combine: {mesh: {path: meshes}}\n")


def _object_array_heightmap(folder: Path) -> Path:
    z = np.empty((2, 2), dtype=object)
    z[:] = 1.0
    np.savez(folder / "hm.npz", z=z, origin_xy_m=[0.0, 0.0], cell_xy_m=[1.0, 1.0])
    return write(folder, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npz}\n")


def _declared_huge_heightmap(folder: Path) -> Path:
    with zipfile.ZipFile(folder / "hm.npz", "w") as archive:
        archive.writestr("z.npy", npy_header((100_000, 100_000)) + bytes(64))
        archive.writestr("origin_xy_m.npy", npy_header((2,)) + bytes(16))
        archive.writestr("cell_xy_m.npy", npy_header((2,)) + np.ones(2).tobytes())
    return write(folder, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npz}\n")


CASES = [
    # -- sensor names are identifiers, unique per list -------------------------------------
    Case(
        "camera-name-absolute-path",
        lambda d: write(d, "s.yaml", "cameras:\n  - name: /abs/ESCAPED\n"),
        ("cameras[0].name = '/abs/ESCAPED'", "1-64 characters of A-Z, a-z, 0-9, _ and -"),
    ),
    Case(
        "camera-name-parent-path",
        lambda d: write(d, "s.yaml", "cameras:\n  - name: ../../ESCAPED\n"),
        ("cameras[0].name = '../../ESCAPED'", "1-64 characters"),
    ),
    Case(
        "lidar-name-with-slash",
        lambda d: write(d, "s.yaml", "lidars:\n  - name: front/left\n"),
        ("lidars[0].name = 'front/left'", "1-64 characters"),
    ),
    Case(
        "camera-name-option-like",
        lambda d: write(d, "s.yaml", "cameras:\n  - name: '-rf'\n"),
        ("cameras[0].name = '-rf'", "not starting with -"),
    ),
    Case(
        "camera-name-too-long",
        lambda d: write(d, "s.yaml", f"cameras:\n  - name: {'a' * 65}\n"),
        ("cameras[0].name = 'aaaa", "1-64 characters"),
    ),
    Case(
        "camera-name-with-newline",
        lambda d: write(d, "s.yaml", 'cameras:\n  - name: "a\\nb"\n'),
        ("cameras[0].name = 'a\\nb'", "1-64 characters"),
    ),
    Case(
        "duplicate-camera-names",
        lambda d: write(d, "s.yaml", "cameras:\n  - name: ipm\n  - name: chase\n  - name: ipm\n"),
        ("cameras[2].name = 'ipm'", "cameras[0] has this name already", "must be unique"),
    ),
    Case(
        "duplicate-lidar-names",
        lambda d: write(d, "s.yaml", "lidars:\n  - name: l1\n  - name: l1\n"),
        ("lidars[1].name = 'l1'", "lidars[0] has this name already"),
    ),
    # -- alias bombs and huge files --------------------------------------------------------
    Case(
        "alias-bomb-ten-deep-ten-long",
        lambda d: write(d, "s.yaml", alias_bomb(10, 10, "description")),
        ("description", "expands to more than 1,000,000 values", "YAML aliases"),
        hang=True,
    ),
    Case(
        "alias-bomb-at-top-level",
        lambda d: write(d, "s.yaml", alias_bomb(10, 10)),
        ("expands to more than 1,000,000 values",),
        hang=True,
    ),
    Case(
        "alias-cycle",
        lambda d: write(d, "s.yaml", "description: &c [*c]\n"),
        ("description", "nested deeper than 32 levels (with YAML aliases expanded)"),
    ),
    Case(
        "fifty-megabyte-list",
        lambda d: write(d, "s.yaml", "unload:\n  waypoints:\n" + "  - [0.0, 1.0]\n" * 3_600_000),
        ("larger than 262,144 bytes, the most a scenario file may hold",),
        hang=True,
    ),
    Case(
        "megabyte-mapping",
        lambda d: write(d, "s.yaml", "cart:\n" + "".join(f"  k{i}: 1\n" for i in range(100_000))),
        ("larger than 262,144 bytes",),
        hang=True,
    ),
    # -- heightmap values ------------------------------------------------------------------
    Case(
        "heightmap-z-1e30",
        lambda d: heightmap_scenario(d, np.full((10, 4), 1e30)),
        ("initial_fill.path = 'hm.npz'", "heights up to 1e+30 m", "at most 3.35 m", "rim"),
    ),
    Case(
        "heightmap-z-in-millimetres",
        lambda d: heightmap_scenario(d, np.full((10, 4), 1200.0)),
        ("initial_fill.path = 'hm.npz'", "heights up to 1200 m", "at most 3.35 m"),
    ),
    Case(
        "heightmap-z-inf",
        lambda d: heightmap_scenario(d, np.full((10, 4), np.inf)),
        ("initial_fill.path = 'hm.npz'", "z holds an infinite height"),
    ),
    Case(
        "heightmap-z-all-nan",
        lambda d: heightmap_scenario(d, np.full((10, 4), np.nan)),
        ("initial_fill.path = 'hm.npz'", "z holds no height"),
    ),
    Case(
        "heightmap-z-0x0",
        lambda d: heightmap_scenario(d, np.zeros((0, 0))),
        ("initial_fill.path = 'hm.npz'", "at least one cell", "(0, 0)"),
    ),
    Case(
        "heightmap-z-below-the-floor",
        lambda d: heightmap_scenario(d, np.full((10, 4), -0.3)),
        ("initial_fill.path = 'hm.npz'", "heights down to -0.3 m", "lowest floor point"),
    ),
    Case(
        "heightmap-beside-the-cart",
        lambda d: heightmap_scenario(d, np.full((10, 4), 0.5), origin=(100.0, 0.0)),
        ("initial_fill.path = 'hm.npz'", "no cell with a height lies over the cart"),
    ),
    # -- fill time step and step count -----------------------------------------------------
    Case(
        "dt-1e-6",
        lambda d: write(d, "s.yaml", "fill: {dt_s: 1.0e-6}\n"),
        ("fill.dt_s = 1e-06", "[0.001, 10] s"),
    ),
    Case(
        "dt-1e-9",
        lambda d: write(d, "s.yaml", "fill: {dt_s: 1.0e-9}\n"),
        ("fill.dt_s = 1e-09", "[0.001, 10] s"),
    ),
    Case(
        "dt-1e-300",
        lambda d: write(d, "s.yaml", "fill: {dt_s: 1.0e-300}\n"),
        ("fill.dt_s = 1e-300", "[0.001, 10] s"),
    ),
    Case(
        "dt-written-as-yaml-text",
        lambda d: write(d, "s.yaml", "fill: {dt_s: 1e-6}\n"),
        ("fill.dt_s = '1e-6'", "must be a number", "YAML reads 1e-6 as text"),
    ),
    Case(
        "too-many-fill-steps",
        lambda d: write(d, "s.yaml", "duration_s: 1000000\nfill: {dt_s: 0.01}\n"),
        ("fill.dt_s = 0.01", "100,000,000 fill steps", "at most 10,000,000"),
    ),
    # -- camera pixels ---------------------------------------------------------------------
    Case(
        "camera-8192-square",
        lambda d: write(
            d, "s.yaml", "cameras:\n  - {name: big, width_px: 8192, height_px: 8192}\n"
        ),
        ("cameras[0].width_px = 8192", "[8, 4096] px"),
    ),
    Case(
        "camera-over-4k-uhd",
        lambda d: write(
            d, "s.yaml", "cameras:\n  - {name: big, width_px: 4096, height_px: 4096}\n"
        ),
        ("cameras[0] (big)", "16,777,216 px", "at most 8,294,400 px", "4K UHD"),
    ),
    # -- bytes, nesting, extends chains, numbers -------------------------------------------
    Case(
        "binary-garbage",
        lambda d: write(d, "s.yaml", bytes(range(256)) * 4),
        ("not UTF-8 text (byte 0x80 at offset 128)",),
    ),
    Case(
        "utf-16",
        lambda d: write(d, "s.yaml", "cart: brandt_1020xr\n".encode("utf-16")),
        ("not UTF-8 text (byte 0xff at offset 0)",),
    ),
    Case(
        "control-characters",
        lambda d: write(d, "s.yaml", b"seed: 1\x00\x01\n"),
        ("not valid YAML", "unacceptable character"),
    ),
    Case(
        "lists-nested-2000-deep",
        lambda d: write(d, "s.yaml", "a: " + "[" * 2000 + "]" * 2000 + "\n"),
        ("refused at line 1", "nested deeper than 32 levels"),
    ),
    Case(
        "mappings-nested-2000-deep",
        lambda d: write(d, "s.yaml", "a: " + "{b: " * 2000 + "1" + "}" * 2000 + "\n"),
        ("refused at line 1", "nested deeper than 32 levels"),
    ),
    Case(
        "extends-chain-of-1200-files",
        lambda d: _chain(d, 1200),
        ("extends = 'chain16.yaml'", "the extends chain is longer than 16 files"),
        named="chain15.yaml",
    ),
    Case(
        "seed-beyond-numpy",
        lambda d: write(d, "s.yaml", "seed: 99999999999999999999999\n"),
        ("seed = 99999999999999999999999", "must be an integer in [0, 9223372036854775807]"),
    ),
    Case(
        "integer-beyond-float",
        lambda d: write(d, "s.yaml", "duration_s: 1" + "0" * 400 + "\n"),
        ("duration_s = 1000", "...", "must be a finite number in (0, 1e+06] s"),
    ),
    # -- files a scenario names ------------------------------------------------------------
    Case(
        "heightmap-not-a-zip",
        lambda d: (
            write(d, "hm.npz", "hello\n"),
            write(d, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npz}\n"),
        )[1],
        ("initial_fill.path = 'hm.npz'", "not an .npz archive"),
    ),
    Case(
        "heightmap-is-an-npy",
        lambda d: (
            np.save(d / "hm.npy", np.zeros((10, 4))),
            write(d, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npy}\n"),
        )[1],
        ("initial_fill.path = 'hm.npy'", "not an .npz archive"),
    ),
    Case(
        "heightmap-missing",
        lambda d: write(d, "s.yaml", "initial_fill: {kind: heightmap, path: nope.npz}\n"),
        ("initial_fill.path = 'nope.npz'", "no such file"),
    ),
    Case(
        "heightmap-without-a-path",
        lambda d: write(d, "s.yaml", "initial_fill: {kind: heightmap}\n"),
        ("initial_fill.path = ''", "kind heightmap needs a file"),
    ),
    Case(
        "heightmap-z-1d",
        lambda d: heightmap_scenario(d, np.zeros(10)),
        ("initial_fill.path = 'hm.npz'", "z must be a 2-D array, got shape (10,)"),
    ),
    Case(
        "heightmap-z-3d",
        lambda d: heightmap_scenario(d, np.zeros((2, 3, 4))),
        ("initial_fill.path = 'hm.npz'", "z must be a 2-D array, got shape (2, 3, 4)"),
    ),
    Case(
        "heightmap-one-value-origin",
        lambda d: heightmap_scenario(d, np.zeros((10, 4)), origin=[0.0]),
        ("initial_fill.path = 'hm.npz'", "origin_xy_m must have shape (2,), got (1,)"),
    ),
    Case(
        "heightmap-cell-0",
        lambda d: heightmap_scenario(d, np.zeros((10, 4)), cell=[0.0, 0.875]),
        ("initial_fill.path = 'hm.npz'", "cell_xy_m must be two sizes in [0.001, 30] m"),
    ),
    Case(
        "heightmap-cell-nan",
        lambda d: heightmap_scenario(d, np.zeros((10, 4)), cell=[np.nan, 0.875]),
        ("initial_fill.path = 'hm.npz'", "cell_xy_m must be two sizes"),
    ),
    Case(
        "heightmap-object-array",
        _object_array_heightmap,
        ("initial_fill.path = 'hm.npz'", "z must hold real numbers"),
    ),
    Case(
        "heightmap-declares-80-gb",
        _declared_huge_heightmap,
        ("initial_fill.path = 'hm.npz'", "(100000, 100000)", "at most 4096 cells a side"),
        hang=True,
    ),
    Case(
        "mesh-missing",
        lambda d: write(d, "s.yaml", "cart: {mesh: {path: nope.obj}}\n"),
        ("cart.mesh.path = 'nope.obj'", "no such file"),
    ),
    Case(
        "mesh-path-with-nul",
        lambda d: write(d, "s.yaml", 'cart: {mesh: {path: "a\\0b.obj"}}\n'),
        ("cart.mesh.path = 'a\\x00b.obj'", "not a path (embedded null byte)"),
    ),
    Case(
        "heightmap-path-too-long",
        lambda d: write(d, "s.yaml", f"initial_fill: {{kind: heightmap, path: {'h' * 300}}}\n"),
        ("initial_fill.path = 'hhh", "cannot look it up (File name too long)"),
    ),
    Case(
        "mesh-is-a-folder",
        _mesh_folder,
        ("combine.mesh.path = 'meshes'", "not a regular file"),
    ),
    Case(
        "mesh-without-triangles",
        lambda d: (
            write(d, "t.obj", "hello\n"),
            write(d, "s.yaml", "tractor: {mesh: {path: t.obj}}\n"),
        )[1],
        ("tractor.mesh.path = 't.obj'", "holds no triangles"),
    ),
    Case(
        "mesh-not-a-mesh-type",
        lambda d: (
            write(d, "notes.txt", "hello\n"),
            write(d, "s.yaml", "tractor: {mesh: {path: notes.txt}}\n"),
        )[1],
        ("tractor.mesh.path = 'notes.txt'", "not a mesh file trimesh can read"),
    ),
    # -- errors in list sections name the file that set the value --------------------------
    Case(
        "camera-error-in-the-users-file",
        lambda d: write(d, "s.yaml", "cameras:\n  - {name: ipm, width_px: 5}\n"),
        ("cameras[0].width_px = 5", "[8, 4096] px"),
        absent=("default.yaml",),
    ),
    Case(
        "lidar-error-in-the-users-file",
        lambda d: write(d, "s.yaml", "lidars:\n  - {name: l, mount: {kind: roof}}\n"),
        ("lidars[0].mount.kind = 'roof'", "auger, combine, cart, world"),
        absent=("default.yaml",),
    ),
    Case(
        "camera-error-in-the-users-base",
        _camera_error_in_user_base,
        ("cameras[0].width_px = 5",),
        named="base.yaml",
        absent=("default.yaml",),
    ),
    # -- extends resolves next to the referencing file -------------------------------------
    Case(
        "extends-missing-file",
        _missing_base_beside_cwd,
        ("extends = 'missing_base.yaml'", "no such scenario file", "sub/missing_base.yaml"),
        named="sub/s.yaml",
    ),
    Case(
        "extends-name-too-long",
        lambda d: write(d, "s.yaml", f"extends: {'a' * 300}.yaml\n"),
        ("extends = 'aaa", "cannot look it up (File name too long)"),
    ),
    Case(
        "extends-unknown-preset",
        lambda d: write(d, "s.yaml", "extends: defualt\n"),
        ("extends = 'defualt'", "not a scenario preset", "did you mean 'default'"),
    ),
    # -- rules across sections, and duplicate keys -----------------------------------------
    Case(
        "level-fill-8-m-above-the-rim",
        lambda d: write(
            d, "s.yaml", "cart: brandt_1020xr\ninitial_fill: {kind: level, level_m: 9.7}\n"
        ),
        ("initial_fill.level_m = 9.7", "above the cart's rim (cart.depth_m = 1.7 m)"),
    ),
    Case(
        "boot-below-the-rim",
        lambda d: write(
            d,
            "s.yaml",
            "combine: {boot_height_m: 1.0}\ninitial_fill: {kind: level, level_m: 1.5}\n",
        ),
        ("combine.boot_height_m = 1.0", "must be above the cart's rim (cart.depth_m = 1.85 m)"),
    ),
    Case(
        "boot-inside-the-heap",
        lambda d: (
            heightmap_scenario(d, np.full((10, 4), 3.0)),
            write(
                d,
                "s.yaml",
                "combine: {boot_height_m: 2.5}\ninitial_fill: {kind: heightmap, path: hm.npz}\n",
            ),
        )[1],
        ("combine.boot_height_m = 2.5", "inside the initial fill, whose top is at 3 m"),
    ),
    Case(
        "start-after-stop",
        lambda d: write(d, "s.yaml", "unload: {start_s: 300, stop_s: 100}\n"),
        ("unload.start_s = 300.0", "must not be after stop_s = 100 s"),
    ),
    Case(
        "stop-before-the-bases-start",
        lambda d: (
            write(d, "base.yaml", "unload: {start_s: 50}\n"),
            write(d, "s.yaml", "extends: base.yaml\nunload: {stop_s: 10}\n"),
        )[1],
        ("unload.start_s = 50.0", "must not be after stop_s = 10 s"),
    ),
    Case(
        "duplicate-top-level-key",
        lambda d: write(d, "s.yaml", "seed: 1\ncart: brandt_1020xr\nseed: 2\n"),
        ("refused at line 3, column 1", "duplicate key 'seed' (first at line 1)"),
    ),
    Case(
        "duplicate-nested-key",
        lambda d: write(d, "s.yaml", "cart:\n  depth_m: 1.5\n  depth_m: 2.0\n"),
        ("refused at line 3, column 3", "duplicate key 'depth_m' (first at line 2)"),
    ),
]


def _named(case: Case, scenario: Path, folder: Path) -> Path:
    return folder / case.named if case.named else scenario


def _check_line(case: Case, line: str, named: str) -> None:
    assert line.startswith(f"{named}: "), line
    for fragment in case.fragments:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    for fragment in case.absent:
        assert fragment not in line, line


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_validate_refuses_in_one_line_within_limits(tmp_path: Path, case: Case) -> None:
    scenario = case.build(tmp_path)
    result = run_validate(str(scenario.relative_to(tmp_path)), tmp_path)
    assert result.returncode == EXIT_BAD_INPUT, (result.returncode, result.stderr[-2000:])
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    prefix = "grainsim: error: "
    assert lines[0].startswith(prefix), lines[0]
    named = _named(case, scenario, tmp_path).relative_to(tmp_path)
    _check_line(case, lines[0].removeprefix(prefix), str(named))


@pytest.mark.parametrize("case", [c for c in CASES if not c.hang], ids=lambda c: c.id)
def test_load_scenario_raises_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, case: Case
) -> None:
    scenario = case.build(tmp_path)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario.relative_to(tmp_path))
    message = str(info.value)
    assert "\n" not in message
    _check_line(case, message, str(_named(case, scenario, tmp_path).relative_to(tmp_path)))
