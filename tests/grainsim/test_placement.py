"""``grainsim placement``: the mounts spec and its bad inputs, the visibility measures on
views with known answers, the score's arithmetic, and a small study run twice."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import EXIT_BAD_INPUT, main
from grainsim.placement import (
    MAE_SCALE_M,
    RIM_FLOOR,
    Visibility,
    auger_occlusion,
    coverage_halves,
    measure_visibility,
    placement_score,
    visible_points,
)
from grainsim.placement_spec import (
    DEFAULT_COMBINE_MOUNTS,
    DEFAULT_GRID,
    default_placements,
    load_mounts,
)
from render.geometry import Label
from scenes import load_scenario
from scenes.world import MountSpec, WorldState
from sensors.camera import PinholeCamera

REQUIRED_COLUMNS = (
    "mount",
    "coverage",
    "coverage_near",
    "coverage_far",
    "both_rims_visible",
    "auger_occlusion",
    "ipm_mae_m",
    "not_ready_rate",
    "cart_lost_rate",
    "rim_translation_error_m",
    "rim_yaw_error_deg",
    "score",
)


def _write(tmp_path: Path, text: str, name: str = "mounts.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- the spec ------------------------------------------------------------------------------


def test_default_study_is_the_auger_grid_plus_the_combine_body() -> None:
    placements = default_placements()
    auger = [p for p in placements if p.mount.kind == "auger"]
    combine = [p for p in placements if p.mount.kind == "combine"]
    assert len(auger) == math.prod(len(v) for v in DEFAULT_GRID.values()) == 36
    assert [p.mount for p in combine] == [m for _, m in DEFAULT_COMBINE_MOUNTS]
    assert sorted({p.mount.along_tube for p in auger}) == list(DEFAULT_GRID["along_tube"])
    assert len({p.name for p in placements}) == len(placements)


def test_grid_is_every_combination_per_kind(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "grid:\n"
        "  auger: {along_tube: [0.5, 0.9], radial_deg: [-20, 20], pitch_deg: 24}\n"
        "  combine: {xyz_m: [1, 1, 4], yaw_deg: [90, 100]}\n",
    )
    placements = load_mounts(path)
    assert [p.mount for p in placements] == [
        MountSpec("auger", along_tube=0.5, radial_deg=-20.0, pitch_deg=24.0),
        MountSpec("auger", along_tube=0.5, radial_deg=20.0, pitch_deg=24.0),
        MountSpec("auger", along_tube=0.9, radial_deg=-20.0, pitch_deg=24.0),
        MountSpec("auger", along_tube=0.9, radial_deg=20.0, pitch_deg=24.0),
        MountSpec("combine", xyz_m=(1.0, 1.0, 4.0), yaw_deg=90.0),
        MountSpec("combine", xyz_m=(1.0, 1.0, 4.0), yaw_deg=100.0),
    ]


def test_random_draws_lie_in_their_ranges_and_follow_the_seed(tmp_path: Path) -> None:
    text = (
        "random: {n: 12, seed: 1, ranges: {along_tube: [0.4, 0.8], pitch_deg: [10, 30]}}\n"
        "mounts:\n  - {name: roof, kind: combine, xyz_m: [1.2, 1.0, 4.15], yaw_deg: 100}\n"
    )
    first = load_mounts(_write(tmp_path, text))
    again = load_mounts(_write(tmp_path, text, "again.yaml"))
    other = load_mounts(_write(tmp_path, text.replace("seed: 1", "seed: 2"), "other.yaml"))
    assert first == again
    assert [p.mount for p in first[:12]] != [p.mount for p in other[:12]]
    assert len(first) == 13
    assert first[-1].name == "roof"
    for p in first[:12]:
        assert p.mount.kind == "auger"
        assert 0.4 <= p.mount.along_tube <= 0.8
        assert 10.0 <= p.mount.pitch_deg <= 30.0
        assert p.mount.radial_deg == 0.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("grd: {}\n", ["grd", "did you mean 'grid'"]),
        ("grid: {auger: {along_tube: [0.5, 1.5]}}\n", ["grid.auger.along_tube[1] = 1.5", "[0, 1]"]),
        ("grid: {auger: {xyz_m: [1, 2, 3]}}\n", ["grid.auger.xyz_m", "unknown key"]),
        ("grid: {tractor: {yaw_deg: 0}}\n", ["grid.tractor", "allowed: auger, combine"]),
        ("grid: {combine: {xyz_m: [1, 2]}}\n", ["grid.combine.xyz_m[0]", "3 finite numbers"]),
        ("grid: {auger: {pitch_deg: []}}\n", ["grid.auger.pitch_deg", "non-empty"]),
        ("random: {seed: 1, ranges: {}}\n", ["random.n", "required"]),
        ("random: {n: 0, seed: 1, ranges: {}}\n", ["random.n = 0", "[1, 500]"]),
        (
            "random: {n: 2, seed: 1, ranges: {along_tube: [0.9, 0.1]}}\n",
            ["random.ranges.along_tube", "lo <= hi"],
        ),
        ("random: {n: 2, seed: 1, kind: cart, ranges: {}}\n", ["random.kind = 'cart'"]),
        ("random: {n: 2, seed: 1, ranges: {radial: [0, 1]}}\n", ["radial_deg"]),
        ("mounts: []\n", ["mounts = []", "non-empty"]),
        ("mounts:\n  - {kind: drone}\n", ["mounts[0].kind = 'drone'", "auger"]),
        ("mounts:\n  - {along_tube: 0.5}\n  - {pitch_deg: steep}\n", ["mounts[1].pitch_deg"]),
        ("mounts:\n  - {name: a}\n  - {name: a, along_tube: 0.2}\n", ["'a'", "twice"]),
        ("mounts:\n  - {along_tube: 0.5}\n  - {along_tube: 0.5, name: b}\n", ["same mount"]),
        ("grid: [1, 2\n", ["not valid YAML"]),
        ("- 1\n", ["top level must be a mapping"]),
    ],
)
def test_bad_spec_exits_2_with_one_line_naming_file_key_and_value(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: list[str]
) -> None:
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    status = main(["placement", "default", "--mounts", str(path), "--out", str(out), "--quiet"])
    assert status == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1, err
    assert str(path) in err[0]
    for piece in expected:
        assert piece in err[0], (piece, err[0])
    assert captured.out == ""
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--states", "0"], "--states 0"),
        (["--conditions", "noon"], "noon"),
        (["--conditions", "night,night"], "repeated"),
        (["--resolution", "4x4"], "--resolution 4x4"),
        (["--resolution", "wide"], "WIDTHxHEIGHT"),
        (["--workers", "0"], "--workers 0"),
        (["--workers", "2", "--ray", "auto"], "exclude each other"),
        (["--rerun", "run.txt"], ".rrd"),
        (["--camera", "chase"], "not a stereo camera"),
        (["--camera", "nope"], "nope"),
        (["--mounts", "missing.yaml"], "missing.yaml"),
        (["--ipm", "truth"], "--ipm 'truth'"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_and_create_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    out = tmp_path / "out"
    status = main(["placement", "default", "--out", str(out), "--quiet", *args])
    assert status == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert expected in err[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_library_errors_name_the_parameter_not_the_option(tmp_path: Path) -> None:
    from grainsim.errors import InputError
    from grainsim.placement_study import make_plan

    missing = tmp_path / "missing.yaml"
    with pytest.raises(InputError) as info:
        load_mounts(missing)
    assert str(info.value) == f"path {missing}: cannot read file (No such file or directory)"
    with pytest.raises(InputError, match=r"^states 0: must be an integer in \[1, 1000\]$"):
        make_plan(load_scenario("default"), states=0)
    with pytest.raises(InputError, match=r"^placements: no placements$"):
        make_plan(load_scenario("default"), [])


def test_out_that_is_a_file_and_unknown_scenario_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x", encoding="utf-8")
    assert main(["placement", "default", "--out", str(afile)]) == EXIT_BAD_INPUT
    assert main(["placement", "no_such_preset", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert "not a directory" in err[0]
    assert "no_such_preset" in err[1]
    assert afile.read_text(encoding="utf-8") == "x"
    assert not (tmp_path / "o").exists()


# -- measures ------------------------------------------------------------------------------


def test_auger_occlusion_counts_auger_pixels_inside_the_opening_only() -> None:
    labels = np.full((40, 60), Label.GRAIN, dtype=np.uint8)
    opening = np.zeros((40, 60), dtype=bool)
    opening[10:30, 20:40] = True  # 400 px
    labels[10:20, 20:30] = Label.AUGER  # 100 px inside
    labels[0:5, :] = Label.AUGER  # outside: not counted
    assert auger_occlusion(labels, opening) == 0.25
    # Whatever lies outside the opening does not count.
    outside_all_auger = labels.copy()
    outside_all_auger[~opening] = Label.AUGER
    assert auger_occlusion(outside_all_auger, opening) == 0.25
    assert math.isnan(auger_occlusion(labels, np.zeros_like(opening)))
    # A ragged opening (a disc) over a scatter of every label: a pixel-by-pixel count.
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:40, 0:60]
    disc = np.hypot(rows - 20.3, cols - 31.7) < 14.0
    scatter = rng.integers(0, len(Label), size=disc.shape).astype(np.uint8)
    inside = [(r, c) for r in range(40) for c in range(60) if disc[r, c]]
    n_auger = sum(int(scatter[r, c]) == Label.AUGER for r, c in inside)
    assert 0 < n_auger < len(inside)
    assert auger_occlusion(scatter, disc) == n_auger / len(inside)


def test_visible_points_need_matching_depth_label_and_image() -> None:
    cam = PinholeCamera.from_hfov(64, 48, 90.0, np.eye(4))  # looks along world +z
    depth = np.full((48, 64), 5.0, dtype=np.float32)
    labels = np.full((48, 64), Label.GRAIN, dtype=np.uint8)
    labels[:, :8] = Label.AUGER
    points = np.array(
        [
            [0.0, 0.0, 5.0],  # on the surface: seen
            [0.0, 0.0, 7.0],  # behind the surface: hidden
            [1.0, 0.5, 5.1],  # within the depth tolerance: seen
            [0.0, 0.0, -5.0],  # behind the camera
            [50.0, 0.0, 5.0],  # outside the image
            [-4.5, 0.0, 5.0],  # its pixel is labelled auger
        ]
    )
    assert visible_points(points, cam, depth, labels).tolist() == [
        True,
        False,
        True,
        False,
        False,
        False,
    ]


def test_coverage_halves_split_at_the_centre_line() -> None:
    cells = np.zeros((32, 18), dtype=bool)
    cells[:, :9] = True  # the near (-y) half
    assert coverage_halves(cells) == (0.5, 1.0, 0.0)


def test_score_formula() -> None:
    mae = 0.02
    assert placement_score(1.0, 1.0, 1.0, 0.0, mae) == pytest.approx(1 / (1 + mae / MAE_SCALE_M))
    assert placement_score(0.81, 0.25, 1.0, 0.0, 0.0) == pytest.approx(0.45)
    assert placement_score(1.0, 0.0, 1.0, 0.0, 0.0) == 0.0
    assert placement_score(1.0, 1.0, 0.0, 0.0, 0.0) == RIM_FLOOR
    assert placement_score(1.0, 1.0, 1.0, 0.25, 0.0) == 0.75
    assert placement_score(1.0, 1.0, 1.0, 0.0, MAE_SCALE_M) == 0.5
    assert placement_score(1.0, 1.0, 1.0, 1.0, None) == 0.0
    assert placement_score(1.0, 1.0, 1.0, 0.0, math.nan) == 0.0


def _flat_world(tmp_path: Path, *, auger_away: bool, level_m: float = 0.9) -> WorldState:
    text = f"initial_fill: {{kind: level, level_m: {level_m}}}\n"
    path = _write(tmp_path, text, "flat.yaml")
    world = load_scenario(path).world_at(0.0)
    world = dataclasses.replace(world, flow_m3s=0.0)
    if auger_away:  # 200 m behind: out of every view below
        shift = np.array([-200.0, 0.0, 0.0])
        world = dataclasses.replace(
            world,
            auger_pivot_world_m=world.auger_pivot_world_m + shift,
            boot_world_m=world.boot_world_m + shift,
        )
    return world


def _view(world: WorldState, pitch_deg: float, mount: MountSpec | None = None) -> Visibility:
    from ipm_eval.perception.stereo_ipm import StereoIPM
    from scenes.world import CameraSpec
    from sensors.capture import StereoCapturer, frame_rng

    if mount is None:  # 6 m above the rim, over the cart centre
        centre = np.asarray(world.T_world_cart)[:3, 3]
        x, y = float(centre[0]), float(centre[1])
        mount = MountSpec("world", xyz_m=(x, y, 8.7), pitch_deg=pitch_deg)
    spec = CameraSpec("top", mount, 640, 360, 130.0, 0.2)
    cap = StereoCapturer(spec).capture(world, frame_rng(0, 0), truth=("depth", "labels"))
    T_cart_left = np.linalg.inv(world.T_world_cart) @ cap.rig.left.T_world_cam
    opening = StereoIPM.opening_mask(cap.rig, T_cart_left, world.cart)
    assert cap.depth_left_m is not None
    assert cap.labels_left is not None
    return measure_visibility(world, cap.rig.left, cap.depth_left_m, cap.labels_left, opening)


def test_camera_straight_above_sees_every_cell_and_both_rims(tmp_path: Path) -> None:
    vis = _view(_flat_world(tmp_path, auger_away=True), pitch_deg=90.0)
    assert vis.cells.all()
    assert vis.rim_near == 1.0
    assert vis.rim_far == 1.0
    assert vis.both_rims
    assert vis.auger_occlusion == 0.0


def test_camera_looking_away_sees_nothing(tmp_path: Path) -> None:
    vis = _view(_flat_world(tmp_path, auger_away=True), pitch_deg=-90.0)
    assert not vis.cells.any()
    assert vis.rim_near == 0.0
    assert vis.rim_far == 0.0
    assert not vis.both_rims
    assert math.isnan(vis.auger_occlusion)


def test_auger_over_the_near_half_hides_only_near_cells(tmp_path: Path) -> None:
    # The boot hangs 1 m inside the near wall: seen from above, the tube covers the near
    # strip of the cart and nothing of the far half.
    vis = _view(_flat_world(tmp_path, auger_away=False), pitch_deg=90.0)
    hidden = ~vis.cells
    assert hidden.any()
    assert not hidden[:, 9:].any()
    assert vis.auger_occlusion > 0.0
    assert vis.rim_far == 1.0


@pytest.mark.parametrize("level_m", [0.0, 1.5])
def test_camera_beside_the_cart_sees_exactly_the_cells_its_rays_reach_over_the_rim(
    tmp_path: Path, level_m: float
) -> None:
    # The combine's cab-roof camera over a flat fill: with the auger away, only the cart's
    # own walls can hide a cell. A ray to a cell clears them iff it is above the rim where it
    # enters the interior column |x| <= L/2, |y| <= W/2 (it descends all the way). Over the
    # bare floor (0 m) every ray passes below the near rim: the outside of the near wall,
    # labelled cart like the floor and within the depth tolerance of the cells just behind
    # it, must not count as the floor.
    from grainsim.placement import cell_surface_points_cart
    from sensors.mounts import mount_pose

    world = _flat_world(tmp_path, auger_away=True, level_m=level_m)
    mount = DEFAULT_COMBINE_MOUNTS[0][1]
    vis = _view(world, 0.0, mount)
    cam = (np.linalg.inv(world.T_world_cart) @ mount_pose(mount, world))[:3, 3]
    cart = world.cart
    half = (0.5 * cart.length_m, 0.5 * cart.width_m)
    d = cell_surface_points_cart(world) - cam
    with np.errstate(divide="ignore"):  # entry into each slab |x_k| <= half_k
        entry = [
            np.minimum((-half[k] - cam[k]) / d[..., k], (half[k] - cam[k]) / d[..., k])
            for k in (0, 1)
        ]
    s_in = np.clip(np.maximum(*entry), 0.0, 1.0)
    clearance = cam[2] + s_in * d[..., 2] - cart.rim_z_m
    assert cam[2] > cart.rim_z_m
    # Rays flatter than 12° onto the surface may miss by more than the depth tolerance
    # (grainsim.placement.DEPTH_TOL_REL): only steeper ones must see their cell.
    elevation_deg = np.degrees(np.arcsin(-d[..., 2] / np.linalg.norm(d, axis=-1)))
    clear = (clearance > 0.05) & (elevation_deg >= 12.0)
    blocked = clearance < -0.05
    assert not vis.cells[blocked].any()
    assert vis.cells[clear].all()
    if level_m == 0.0:
        assert blocked.all()
    else:
        assert clear.sum() > 50
        assert blocked.sum() > 50


# -- a study -------------------------------------------------------------------------------


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def test_small_study_ranks_by_score_and_writes_the_same_bytes_twice(tmp_path: Path) -> None:
    spec = _write(
        tmp_path,
        "mounts:\n"
        "  - {kind: auger, along_tube: 0.7, pitch_deg: 24}\n"
        "  - {kind: auger, along_tube: 0.3, radial_deg: 20, pitch_deg: 12}\n"
        "  - {name: cab roof, kind: combine, xyz_m: [1.2, 1.0, 4.15], yaw_deg: 100,"
        " pitch_deg: 25}\n",
    )
    common = ["--mounts", str(spec), "--states", "2", "--conditions", "day_auger_on"]
    common += ["--resolution", "320x180", "--quiet"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["placement", "default", "--out", str(a), *common]) == 0
    assert main(["placement", "default", "--out", str(b), "--workers", "2", *common]) == 0
    for name in ("placements.csv", "summary.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs between runs"
    rows = _csv(a / "placements.csv")
    assert set(REQUIRED_COLUMNS) <= set(rows[0])
    assert [int(r["rank"]) for r in rows] == [1, 2, 3]
    scores = [float(r["score"]) for r in rows]
    assert scores == sorted(scores, reverse=True)
    assert {r["mount"] for r in rows} == {
        "auger t0.70 r+0 p+24",
        "auger t0.30 r+20 p+12",
        "cab roof",
    }
    for r in rows:
        # The tracking IPM (the default): a cart_lost frame is one of the not_ready ones.
        reasons = dict(item.split(":") for item in r["not_ready_reasons"].split())
        lost = int(reasons.get("cart_lost", 0))
        assert float(r["cart_lost_rate"]) == lost / int(r["frames"])
        assert float(r["not_ready_rate"]) == sum(map(int, reasons.values())) / int(r["frames"])
        assert (r["rim_translation_error_m"] == "") is (lost == int(r["frames"]))
        assert 0.0 <= float(r["coverage"]) <= 1.0
        assert float(r["coverage"]) == pytest.approx(
            0.5 * (float(r["coverage_near"]) + float(r["coverage_far"])), abs=2e-6
        )
    # The seed's first conclusion, decided from the CSV's rows: the best auger row against
    # the one combine-body row.
    summary = json.loads((a / "summary.json").read_text(encoding="utf-8"))
    assert summary["ipm_mode"] == "tracked"
    auger_rows = [r for r in rows if r["mount"].startswith("auger ")]
    (body_row,) = [r for r in rows if r["mount"] == "cab roof"]
    best_auger_row = max(auger_rows, key=lambda r: float(r["score"]))
    versus = summary["auger_vs_combine_body"]
    assert versus["best_auger"]["mount"] == best_auger_row["mount"]
    assert versus["best_auger"]["score"] == pytest.approx(float(best_auger_row["score"]), abs=1e-6)
    assert versus["best_combine_body"]["mount"] == "cab roof"
    assert versus["best_combine_body"]["score"] == pytest.approx(float(body_row["score"]), abs=1e-6)
    assert summary["auger_beats_combine_body"] is (
        float(best_auger_row["score"]) > float(body_row["score"])
    )
    assert summary["mid_tube_beats_boot"] is None  # no candidate beyond the middle
    figures = sorted(p.name for p in (a / "figures").iterdir())
    assert len(figures) == 4
    assert figures[0].startswith("rank001_")
