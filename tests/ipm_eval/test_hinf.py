"""The shipped H∞ movement controller against the seed's figures (section 4.1.2).

Linear-model checks use the continuous K from the JSON and the continuous plants; the
nudge-quantised checks through the MachineSync simulator live in test_movement.py.
"""

from __future__ import annotations

import json
import time

import control as ct
import numpy as np
import pytest

from ipm_eval.hinf import (
    REGENERATE_COMMAND,
    SynthesisError,
    data_path,
    default_weights,
    effort_weight,
    hinf_controller,
    load_design,
    machine_sync_plant,
    performance_weight,
    residualise_fast_poles,
    synthesise,
)

T_S = np.linspace(0.0, 80.0, 8001)  # 10 ms grid, long enough for every tail


def settling_time(t: np.ndarray, y: np.ndarray, final: float, band: float) -> float:
    """Time after which |y − final| stays <= band (s)."""
    outside = np.nonzero(np.abs(y - final) > band)[0]
    return 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)])


@pytest.fixture(scope="module")
def k() -> ct.StateSpace:
    return hinf_controller()


def test_json_document_is_complete() -> None:
    doc = load_design()
    for key in ("A", "B", "C", "D", "gamma", "w_p", "w_u", "plant"):
        assert key in doc
    assert doc["regenerate"] == REGENERATE_COMMAND
    assert doc["python_control_version"].startswith("0.10")
    assert isinstance(doc["slycot_version"], str)
    w_p, w_u = default_weights()
    np.testing.assert_allclose(doc["w_p"]["num"], w_p.num[0][0])
    np.testing.assert_allclose(doc["w_u"]["den"], w_u.den[0][0])
    assert 0.0 < doc["gamma"] < 1.0  # every weight spec met (Eq. 4.4)


def test_controller_is_stable_and_well_conditioned(k: ct.StateSpace) -> None:
    assert np.all(np.real(ct.poles(k)) < 0.0)
    assert np.max(np.abs(k.A)) < 1e3  # the mixsyn pole near −1e8 was residualised


def test_weights_have_the_fig_4_5_shape() -> None:
    w_p, w_u = default_weights()
    # W_P: large at low frequency, below 1 above the cut-off
    assert abs(w_p(0.0)) > 20.0
    assert abs(w_p(1j * 100.0)) < 1.0
    # W_U: bounded effort penalty at low frequency rising at high frequency
    assert abs(w_u(1j * 1e-3)) == pytest.approx(0.3, rel=1e-3)
    assert abs(w_u(1j * 1e4)) == pytest.approx(3.0, rel=1e-2)


def test_h_infinity_norm_of_the_weighted_sensitivities(k: ct.StateSpace) -> None:
    """max_ω sqrt(|W_P S|² + |W_U K S|²) equals γ (Eq. 4.4) on a dense grid."""
    g = machine_sync_plant()
    w_p, w_u = default_weights()
    w = np.logspace(-4, 4, 4000)
    s_ = 1.0 / (1.0 + (k * g)(1j * w))
    m = np.sqrt(np.abs(w_p(1j * w) * s_) ** 2 + np.abs(w_u(1j * w) * k(1j * w) * s_) ** 2)
    assert m.max() == pytest.approx(load_design()["gamma"], rel=2e-3)


def test_loop_margins(k: ct.StateSpace) -> None:
    """Seed Fig. 4.6: phase margin 85°, gain crossover 0.49 rad/s."""
    _, pm, _, wc = ct.margin(k * machine_sync_plant())
    assert pm >= 60.0
    assert 0.3 <= wc <= 0.8


def test_open_loop_step_settling_small_plant() -> None:
    """The open-loop G_S takes about 18 s to settle (seed Fig. 4.7a); the model plant
    settles (5 %) in 13.8 s, so the band is wide."""
    _, y = ct.step_response(machine_sync_plant(), T_S)
    assert 12.0 <= settling_time(T_S, 0.8 * y, 0.8, 0.04) <= 20.0


def test_closed_loop_step_small_plant(k: ct.StateSpace) -> None:
    """Seed Fig. 4.7a: a 0.8 m step settles (5 %) in 7 s with no overshoot."""
    _, y = ct.step_response(ct.feedback(k * machine_sync_plant(), 1), T_S)
    y = 0.8 * y
    assert settling_time(T_S, y, 0.8, 0.04) <= 7.0
    assert y.max() <= 0.8 * (1 + 1e-3)
    assert np.all(np.diff(y[T_S <= 10.0]) >= -1e-6)  # monotone: no oscillation


def test_disturbance_rejection_small_plant(k: ct.StateSpace) -> None:
    """Seed Fig. 4.7b: a 0.2 m input disturbance is rejected in about 13 s; open loop
    keeps the 0.2 m error."""
    g = machine_sync_plant()
    _, y = ct.step_response(0.2 * ct.feedback(g, k), T_S)
    assert settling_time(T_S, y, 0.0, 0.01) <= 16.0
    _, y_open = ct.step_response(0.2 * g, T_S)
    assert y_open[-1] == pytest.approx(0.2, abs=1e-6)


def test_large_plant_step_and_disturbance(k: ct.StateSpace) -> None:
    """Seed Fig. 4.8: stable on G_L, about 4 % overshoot on a 3 m step; the 0.2 m
    disturbance is rejected (seed: about 25 s)."""
    g_l = machine_sync_plant("large")
    loop = ct.feedback(k * g_l, 1)
    assert np.all(np.real(ct.poles(loop)) < 0.0)
    _, y = ct.step_response(3.0 * loop, T_S)
    assert y.max() <= 3.0 * 1.05
    assert settling_time(T_S, y, 3.0, 0.15) <= 10.0
    _, yd = ct.step_response(0.2 * ct.feedback(g_l, k), T_S)
    assert settling_time(T_S, yd, 0.0, 0.01) <= 25.0


def test_residualisation_keeps_the_frequency_response() -> None:
    s = ct.tf("s")
    slow = 2.0 * (s + 1.0) / ((s + 0.1) * (s + 5.0))
    fast = slow * 1e7 / (s + 1e7)
    reduced = residualise_fast_poles(ct.ss(fast))
    assert reduced.nstates == 2
    w = 1j * np.logspace(-3, 2, 50)
    np.testing.assert_allclose(reduced(w), slow(w), rtol=1e-4)


# -- guards ---------------------------------------------------------------------------------


def test_missing_w2_fails_fast() -> None:
    w_p, _ = default_weights()
    t0 = time.monotonic()
    with pytest.raises(SynthesisError, match=r"input check: `w_u \(w2\)` is None"):
        synthesise(machine_sync_plant(), w_p, None)
    assert time.monotonic() - t0 < 1.0


def test_zero_w2_fails_fast() -> None:
    w_p, _ = default_weights()
    with pytest.raises(SynthesisError, match="identically zero"):
        synthesise(machine_sync_plant(), w_p, ct.tf([0.0], [1.0]))


def test_no_stabilising_controller_hits_the_time_limit() -> None:
    """An unstable mode the input cannot reach: no K stabilises it and mixsyn hangs."""
    pytest.importorskip("slycot")
    plant = ct.ss([[-1.0, 0.0], [0.0, 1.0]], [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]])
    w_p, w_u = default_weights()
    t0 = time.monotonic()
    with pytest.raises(SynthesisError, match="time limit"):
        synthesise(plant, w_p, w_u, time_limit_s=8.0)
    assert time.monotonic() - t0 < 15.0


def test_resynthesis_matches_the_shipped_controller(k: ct.StateSpace) -> None:
    """Realisations may differ, so compare γ, K(jω) and the loop margins."""
    pytest.importorskip("slycot")
    w_p = performance_weight(1.2, 0.7, 0.03)
    w_u = effort_weight(0.3, 5.0, 10.0)
    result = synthesise(machine_sync_plant(), w_p, w_u, time_limit_s=60.0)
    assert result.gamma == pytest.approx(load_design()["gamma"], rel=1e-3)
    w = 1j * np.logspace(-3, 3, 200)
    np.testing.assert_allclose(result.controller(w), k(w), rtol=1e-3)
    g = machine_sync_plant()
    _, pm_new, _, wc_new = ct.margin(result.controller * g)
    _, pm_old, _, wc_old = ct.margin(k * g)
    assert pm_new == pytest.approx(pm_old, abs=0.1)
    assert wc_new == pytest.approx(wc_old, rel=1e-3)


def test_data_file_is_valid_json() -> None:
    with data_path().open(encoding="utf-8") as fh:
        json.load(fh)
