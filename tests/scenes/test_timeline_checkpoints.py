"""The timeline's checkpoints (scenes/world.py): a world asked for out of order, made from
a checkpoint, equals the world of a fresh timeline bit for bit (in the aligned world and in
the field world with rising dust), the checkpoint is the latest one at or before the time
(so only the steps after it are replayed), and the checkpoints stay within their byte
budget, thinned to an even spacing, without changing an answer."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import pickle

import numpy as np
import pytest

import scenes
from scenes import world as world_module
from scenes.fill_model import GrainFillModel
from scenes.world import MIN_CHECKPOINT_STEPS, Timeline, WorldState

#: Scenario A's first 30 s: 150 fill steps of 0.2 s, checkpoints every 25 steps.
ALIGNED = dataclasses.replace(scenes.load_scenario("scenario_a"), duration_s=30.0)
#: The field world with rising dust (terrain, articulation, vibration, plume), 30 s.
FIELD = dataclasses.replace(scenes.load_scenario("field_dust"), duration_s=30.0)
#: Times asked out of order: back, forward past checkpoints, to the ends, twice the same.
TIMES_S = (17.3, 4.1, 12.0, 29.9, 0.0, 5.0, 25.0, 12.0, 30.0)
#: The n-th checkpoint's size in the growth test is n / GROWTH_PARTS of the budget (chosen:
#: twelve checkpoints of 25 steps over 60 s would hold 3.9 budgets).
GROWTH_PARTS = 20
#: Most bytes a pickle of the fill model adds to its arrays' (the specs, the scalars).
PICKLE_OVERHEAD_BYTES = 64_000


def _bits(value: object) -> bytes:
    """The bytes of ``value`` as a float64 array (NaN payloads included)."""
    return np.ascontiguousarray(np.asarray(value, dtype=np.float64)).tobytes()


def _assert_same_world(got: WorldState, want: WorldState) -> None:
    """Every field of the two worlds equal bit for bit, the plume's puffs read at the
    world's time and at the end of the scenario too."""
    assert got.t_s == want.t_s
    assert got.grain.z.dtype == want.grain.z.dtype
    assert got.grain.z.tobytes() == want.grain.z.tobytes()
    assert np.array_equal(got.grain.valid, want.grain.valid)
    assert _bits(got.grain.origin_xy_m) == _bits(want.grain.origin_xy_m)
    assert _bits(got.grain.cell_xy_m) == _bits(want.grain.cell_xy_m)
    for name in (
        "T_world_combine",
        "T_world_tractor",
        "T_world_cart",
        "auger_pivot_world_m",
        "boot_world_m",
        "exit_velocity_cart_mps",
        "impact_xy_m",
    ):
        assert _bits(getattr(got, name)) == _bits(getattr(want, name)), name
    assert got.flow_m3s == want.flow_m3s
    assert got.motion is not None
    assert want.motion is not None
    assert got.motion.pour_cart_m == want.motion.pour_cart_m
    assert got.motion.boot_cart_m == want.motion.boot_cart_m
    assert got.motion.boot_rate_cart_mps == want.motion.boot_rate_cart_mps
    assert (got.plume is None) == (want.plume is None)
    if got.plume is not None and want.plume is not None:
        assert got.plume.puff_count == want.plume.puff_count
        for t in (got.t_s, got.motion.scenario.duration_s):
            for a, b in zip(got.plume.airborne_puffs(t), want.plume.airborne_puffs(t), strict=True):
                assert a.dtype == b.dtype
                assert a.tobytes() == b.tobytes()
            assert got.plume.emitted(t) == want.plume.emitted(t)
            assert got.plume.settled(t) == want.plume.settled(t)
            assert got.plume.left(t) == want.plume.left(t)


@pytest.mark.parametrize("scenario", [ALIGNED, FIELD], ids=["aligned", "field_dust"])
def test_out_of_order_times_equal_a_fresh_timeline_bit_for_bit(
    scenario: scenes.Scenario,
) -> None:
    timeline = Timeline(scenario)
    for t_s in TIMES_S:
        _assert_same_world(timeline.world_at(t_s), Timeline(scenario).world_at(t_s))
    assert timeline.checkpoint_steps  # the answers above came from checkpoints too
    end = timeline.world_at(scenario.duration_s)
    if scenario is FIELD:  # the plume and the field are compared, not absent
        assert end.plume is not None
        assert end.plume.puff_count > 0
        assert end.terrain is not None


def test_a_world_is_made_from_the_latest_checkpoint_at_or_before_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    steps = []
    step = GrainFillModel.step

    def counted(self: GrainFillModel, *args: object, **kwargs: object) -> object:
        steps.append(1)
        return step(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(GrainFillModel, "step", counted)
    timeline = Timeline(ALIGNED)
    timeline.world_at(29.9)  # 149 steps from t = 0
    assert len(steps) == 149
    every = MIN_CHECKPOINT_STEPS
    assert timeline.checkpoint_steps == tuple(range(every, 150, every))
    # (from, to, steps replayed): back to 60 steps from the checkpoint at 50; forward from
    # 60 past the checkpoints to 135 steps from the one at 125; forward without one between.
    for t_s, replayed in ((12.0, 60 - 50), (27.0, 135 - 125), (29.0, 145 - 135)):
        steps.clear()
        timeline.world_at(t_s)
        assert len(steps) == replayed, t_s
    steps.clear()
    timeline.world_at(4.0)  # before the first checkpoint: from t = 0
    assert len(steps) == 20


def test_checkpoints_stay_within_their_budget_thinned_evenly(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    probe = Timeline(ALIGNED)
    probe.world_at(MIN_CHECKPOINT_STEPS * ALIGNED.fill.dt_s)
    (first,) = probe.checkpoint_steps
    one = probe._checkpoints[first][1]
    # The count holds every array of the plants: pickle writes each one's bytes, plus a
    # little for the rest (the specs, the scalars).
    pickled = len(pickle.dumps(copy.deepcopy((probe._model, probe._plume)), protocol=5))
    assert 0 < one <= pickled <= one + PICKLE_OVERHEAD_BYTES
    monkeypatch.setattr(world_module, "CHECKPOINT_BUDGET_BYTES", int(2.5 * one))
    timeline = Timeline(ALIGNED)
    timeline.world_at(30.0)
    # 2.5 checkpoints fit: 6 of them every 25 steps over the 150 do not, nor 3 every 50;
    # 1 every 100 does.
    assert timeline.checkpoint_steps == (100,)
    for t_s in (29.0, 3.0, 21.1, 30.0):
        _assert_same_world(timeline.world_at(t_s), Timeline(ALIGNED).world_at(t_s))
    monkeypatch.setattr(world_module, "CHECKPOINT_BUDGET_BYTES", 1)
    none_kept = Timeline(ALIGNED)
    for t_s in (20.0, 7.5):
        _assert_same_world(none_kept.world_at(t_s), Timeline(ALIGNED).world_at(t_s))
    assert none_kept.checkpoint_steps == ()


def test_checkpoints_of_growing_sizes_never_pass_the_budget(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    budget = world_module.CHECKPOINT_BUDGET_BYTES
    sizes = itertools.count(budget // GROWTH_PARTS, budget // GROWTH_PARTS)
    monkeypatch.setattr(world_module, "_array_bytes", lambda _value, _depth: next(sizes))
    scenario = dataclasses.replace(ALIGNED, duration_s=60.0)
    timeline = Timeline(scenario)
    for t_s in (60.0, 10.0, 45.0):
        timeline.world_at(t_s)
        kept = timeline._checkpoints
        assert kept
        assert sum(n for _, n in kept.values()) <= budget
        every = timeline._checkpoint_steps
        assert every % MIN_CHECKPOINT_STEPS == 0
        assert (every // MIN_CHECKPOINT_STEPS).bit_count() == 1  # a power of two
        assert all(k % every == 0 for k in kept)
