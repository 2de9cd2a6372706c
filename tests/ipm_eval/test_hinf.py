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

from ipm_eval.control.hinf import (
    EFFORT_WEIGHT,
    PERFORMANCE_WEIGHT,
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
from scenes.constants import SMALL_NUDGE_LIMIT_M
from scenes.machine_sync import PLANT_COEFFICIENTS

T_S = np.linspace(0.0, 80.0, 8001)  # 10 ms grid, long enough for every tail

#: Largest steady-state error of a step, relative: the seed's W_P "large penalty on low
#: frequency reduces the steady state error" (section 4.1.2), held to 0.5 %.
STEADY_STATE_ERROR_MAX = 0.005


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
    # W_P: 1/A at low frequency, 1/M (below 1) above the cut-off. γ < 1 then bounds
    # |S(0)| by A γ, so 1/A must exceed 1/0.5 %.
    assert abs(w_p(0.0)) == pytest.approx(1.0 / PERFORMANCE_WEIGHT["low_freq_gain"], rel=1e-9)
    assert abs(w_p(0.0)) >= 1.0 / STEADY_STATE_ERROR_MAX
    assert abs(w_p(1j * 1e4)) == pytest.approx(
        1.0 / PERFORMANCE_WEIGHT["high_freq_gain_inv"], rel=1e-3
    )
    assert abs(w_p(1j * 100.0)) < 1.0
    # W_U: bounded effort penalty k at low frequency rising to k r at high frequency
    k_u, rise = EFFORT_WEIGHT["gain"], EFFORT_WEIGHT["rise"]
    assert abs(w_u(1j * 1e-3)) == pytest.approx(k_u, rel=1e-3)
    assert abs(w_u(1j * 1e4)) == pytest.approx(k_u * rise, rel=1e-2)
    assert rise > 1.0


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
    assert y.max() <= y[-1] * (1 + 1e-3)  # none above its own final value either
    assert np.all(np.diff(y[T_S <= 10.0]) >= -1e-6)  # monotone: no oscillation


@pytest.mark.parametrize("which", ["small", "large"])
def test_closed_loop_dc_gain_is_one(k: ct.StateSpace, which: str) -> None:
    """T(0) = K(0) G(0) / (1 + K(0) G(0)), evaluated at s = 0: a step's steady-state error
    1 − T(0) is at most 0.5 %, on G_S and on G_L (both have unit DC gain)."""
    g = machine_sync_plant(which)
    assert complex(g(0.0)) == pytest.approx(1.0, abs=1e-12)
    t_0 = complex(ct.feedback(k * g, 1)(0.0))
    assert abs(t_0.imag) < 1e-12
    assert abs(1.0 - t_0.real) <= STEADY_STATE_ERROR_MAX
    # an input disturbance d leaves G(0) S(0) d = (1 − T(0)) d
    gs_0 = complex(ct.feedback(g, k)(0.0))
    assert gs_0.real == pytest.approx(1.0 - t_0.real, rel=1e-6, abs=1e-12)


def test_closed_loop_step_final_value_small_plant(k: ct.StateSpace) -> None:
    """The simulated 0.8 m step ends within 0.5 % (4 mm) of 0.8 m, and has ended: the last
    20 s move it by less than 0.1 mm."""
    _, y = ct.step_response(ct.feedback(k * machine_sync_plant(), 1), T_S)
    y = 0.8 * y
    assert np.ptp(y[T_S >= 60.0]) < 1e-4
    assert y[-1] == pytest.approx(0.8, abs=STEADY_STATE_ERROR_MAX * 0.8)


def test_control_effort_stays_below_the_small_nudge_limit(k: ct.StateSpace) -> None:
    """The adjusted desired location u of an 0.8 m step (K S, Eq. 4.2) peaks below the 1 m
    small-nudge limit, so Machine Sync keeps G_S (Fig. 4.5a), and ends at the step."""
    _, u = ct.step_response(ct.feedback(k, machine_sync_plant()), T_S)
    u = 0.8 * u
    assert u.max() < SMALL_NUDGE_LIMIT_M
    assert u[-1] == pytest.approx(0.8, abs=STEADY_STATE_ERROR_MAX * 0.8)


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
    assert y[-1] == pytest.approx(3.0, abs=STEADY_STATE_ERROR_MAX * 3.0)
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
    w_p, w_u = default_weights()
    result = synthesise(machine_sync_plant(), w_p, w_u, time_limit_s=60.0)
    assert result.gamma == pytest.approx(load_design()["gamma"], rel=1e-3)
    w = 1j * np.logspace(-3, 3, 200)
    np.testing.assert_allclose(result.controller(w), k(w), rtol=1e-3)
    g = machine_sync_plant()
    _, pm_new, _, wc_new = ct.margin(result.controller * g)
    _, pm_old, _, wc_old = ct.margin(k * g)
    assert pm_new == pytest.approx(pm_old, abs=0.1)
    assert wc_new == pytest.approx(wc_old, rel=1e-3)


def test_data_file_records_the_module_weights_and_plant() -> None:
    """The shipped JSON was written from this module's weights and plant (a weight edited
    without re-running the regenerate command fails here), and its K is a SISO
    state-space of consistent shape."""
    with data_path().open(encoding="utf-8") as fh:
        doc = json.load(fh)
    assert {key: doc["w_p"][key] for key in PERFORMANCE_WEIGHT} == PERFORMANCE_WEIGHT
    assert {key: doc["w_u"][key] for key in EFFORT_WEIGHT} == EFFORT_WEIGHT
    w_p = performance_weight(**PERFORMANCE_WEIGHT)
    w_u = effort_weight(**EFFORT_WEIGHT)
    for key, w in (("w_p", w_p), ("w_u", w_u)):
        np.testing.assert_allclose(doc[key]["num"], w.num[0][0], rtol=1e-12)
        np.testing.assert_allclose(doc[key]["den"], w.den[0][0], rtol=1e-12)
    assert (doc["plant"]["name"], doc["plant"]["which"]) == ("ivt3", "small")
    num, den = PLANT_COEFFICIENTS["ivt3"]["small"]
    assert (doc["plant"]["num"], doc["plant"]["den"]) == (list(num), list(den))
    n = len(doc["A"])
    assert n >= 1
    assert np.shape(doc["A"]) == (n, n)
    assert np.shape(doc["B"]) == (n, 1)
    assert np.shape(doc["C"]) == (1, n)
    assert np.shape(doc["D"]) == (1, 1)
    for key in "ABCD":
        assert np.all(np.isfinite(np.asarray(doc[key], dtype=float))), key
