"""``python -m benchmark fill``: speed and accuracy of the grain fill model.

The reference unload of seed section 3.1.3 (S660 into an empty Parker 1348, cell 8.5 cm,
dt 0.2 s, 3.8 bu/s for 384 s, a long dwell at the front that spills, then to the back) is
run by our model (the compiled kernel of :mod:`scenes.fill_kernel`) and, in the same run,
by :class:`benchmark.fill_reference.StraightforwardFillModel` (the same algorithm in
plain Python: region grown with a deque, frontier in a heap, Δh by bisection). The
figures: wall time, real-time factor (simulated seconds per wall second), the ratio
between the two, their heightmap difference and our mass balance.
Then the model's own knobs, cell size × time step, each with its wall time and its
heightmap error on the 32 × 18 IPM grid against the finest setting: the speed/accuracy
trade a user picks from.

Our model is timed warm: the numba kernel runs once before any timing, so compile (or
cache load) time is not in the figures. Both models are timed the same way: the best of
:data:`REPEATS` runs each, the two alternating so a change in the machine's load falls on
both.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

import scenes
from benchmark.fill_reference import StraightforwardFillModel
from scenes import GrainFillModel, Scenario
from scenes.constants import BUSHEL_M3

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

#: Knob grid of the full run: cell sizes (m) × time steps (s). The finest pair is the
#: reference the others' errors are measured against.
KNOB_CELLS_M = (0.04, 0.085, 0.17)
KNOB_DTS_S = (0.05, 0.2, 1.0)
#: The quick run: a short unload and two knob settings.
QUICK_DURATION_S = 20.0
QUICK_KNOBS = ((0.085, 0.2), (0.17, 1.0))
#: Timed runs of each model on the reference unload; the best of each counts. A knob
#: setting is repeated only while its runs so far took less than the budget, s.
REPEATS = 3
KNOB_REPEAT_BUDGET_S = 3.0
#: Targets of the issue, printed next to the figures (a benchmark measures; it never fails).
TARGET_REALTIME_FACTOR = 300.0
TARGET_SPEEDUP = 20.0
TARGET_VOLUME_ERROR_REL = 1e-6
#: The seed's MATLAB implementation: 384 s simulated in 89 s on an Intel Core i7-8700
#: (seed section 3.1.3).
SEED_REALTIME_FACTOR = 384.0 / 89.0


def reference_unload() -> Scenario:
    """The reference unload of seed section 3.1.3: the ``default`` scenario (cart, grain,
    combine stream, auger path, cell size, time step, duration). The one place the
    benchmark's unload is defined."""
    return scenes.load_scenario("default")


class _PourTimer(GrainFillModel):
    """A fill model that adds up the wall time spent pouring (``pour_s``, s), to separate
    the pour itself from the per-step work the two models share (impact point, jostling,
    bookkeeping)."""

    pour_s = 0.0

    def _pour_cells(
        self, flat: np.ndarray, seed: int, impact: tuple[float, float], volume_m3: float
    ) -> tuple[np.ndarray, np.ndarray, float, int]:
        start = time.perf_counter()
        try:
            return super()._pour_cells(flat, seed, impact, volume_m3)
        finally:
            self.pour_s += time.perf_counter() - start


class _TimedStraightforward(_PourTimer, StraightforwardFillModel):
    """:class:`StraightforwardFillModel` with the pour timer."""


#: Model attributes that define the problem a pour solves; :func:`_build` checks them.
_PROBLEM_ATTRIBUTES = (
    "cart",
    "grain",
    "cell_m",
    "rim_z_m",
    "_full_shape",
    "_x0",
    "_y0",
    "_tan_front",
    "_tan_back",
    "_stream_dir",
    "_exit_velocity",
    "_jostle_sigma_m",
    "_interior_flat",
    "_base",
    "_height",
)


def _build(scenario: Scenario, cls: type[GrainFillModel], cell_m: float) -> GrainFillModel:
    """A ``cls`` model of the scenario, checked to be configured like
    ``scenario.fill_model(cell_m)`` so both implementations run the same problem."""
    model = cls(
        scenario.cart,
        scenario.grain,
        cell_m=cell_m,
        exit_velocity_mps=scenario.combine.exit_velocity_cart_mps(),
    )
    model.reset(scenario.initial_heightmap(model))
    expected = scenario.fill_model(cell_m)
    for key in _PROBLEM_ATTRIBUTES:
        got, want = getattr(model, key), getattr(expected, key)
        same = np.array_equal(got, want) if isinstance(want, np.ndarray) else got == want
        if not same:
            raise RuntimeError(
                f"{cls.__name__} built for the benchmark differs from scenario.fill_model() "
                f"in {key!r}: {got!r} != {want!r}; update benchmark.fill._build"
            )
    return model


@dataclass(frozen=True)
class _Run:
    """One timed unload: the model in its final state, the wall time and the CPU time of
    this process (s; CPU time is what other load on the machine does not inflate)."""

    model: GrainFillModel
    wall_s: float
    cpu_s: float


def _unload(
    scenario: Scenario, cls: type[GrainFillModel], cell_m: float, dt_s: float, duration_s: float
) -> _Run:
    model = _build(scenario, cls, cell_m)
    start, start_cpu = time.perf_counter(), time.process_time()
    scenes.simulate_unload(
        model, scenario.unload, dt_s, duration_s, boot_z_m=scenario.combine.boot_height_m
    )
    return _Run(model, time.perf_counter() - start, time.process_time() - start_cpu)


def _best_unload(
    scenario: Scenario, cell_m: float, dt_s: float, duration_s: float, repeats: int
) -> _Run:
    """Our model's fastest of up to ``repeats`` runs, repeating only while the runs so far
    took less than :data:`KNOB_REPEAT_BUDGET_S`."""
    runs = [_unload(scenario, GrainFillModel, cell_m, dt_s, duration_s)]
    while len(runs) < repeats and sum(r.wall_s for r in runs) < KNOB_REPEAT_BUDGET_S:
        runs.append(_unload(scenario, GrainFillModel, cell_m, dt_s, duration_s))
    return min(runs, key=lambda r: r.wall_s)


def _warm_up(scenario: Scenario) -> float:
    """Run the numba kernel once (a few steps on a coarse grid) so its compile or cache
    load is not timed; returns the time that took, s."""
    start = time.perf_counter()
    model = scenario.fill_model(KNOB_CELLS_M[-1])
    scenes.simulate_unload(
        model, scenario.unload, 1.0, 2.0, boot_z_m=scenario.combine.boot_height_m
    )
    return time.perf_counter() - start


def _volume_error_rel(model: GrainFillModel) -> float:
    """|poured − (in cart + spilled)| / poured of a model after an unload."""
    poured = model.poured_m3
    return abs(poured - (model.grain_volume_m3 + model.spilled_m3)) / poured


def _interior(model: GrainFillModel) -> np.ndarray:
    """(nx, ny) float64 surface over the cart interior, m."""
    return model.surface_m[model.interior_slice]


def _ipm(model: GrainFillModel, scenario: Scenario) -> np.ndarray:
    """(32, 18) float64 IPM-grid surface, m (NaN where the grid has no value)."""
    grid = model.heightmap.to_ipm_grid(scenario.cart.length_m, scenario.cart.width_m)
    return np.where(grid.valid, grid.z.astype(np.float64), np.nan)


def run(quick: bool = False, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the benchmark; returns its figures (all floats finite, SI units unless the key
    says otherwise). ``quick`` shrinks it to a 20 s unload and two knob settings.
    ``progress`` is an optional callable taking one line of text."""
    note = progress if progress is not None else (lambda _text: None)
    scenario = reference_unload()
    cell_m, dt_s = scenario.fill.cell_m, scenario.fill.dt_s
    duration_s = QUICK_DURATION_S if quick else scenario.duration_s
    load_start = os.getloadavg()[0]
    warm_s = _warm_up(scenario)

    repeats = 1 if quick else REPEATS
    runs: list[_Run] = []
    peer_runs: list[_Run] = []
    for k in range(repeats):
        note(f"fill: run {k + 1}/{repeats} of each model, {duration_s:g} s at dt {dt_s:g} s ...")
        runs.append(_unload(scenario, _PourTimer, cell_m, dt_s, duration_s))
        peer_runs.append(_unload(scenario, _TimedStraightforward, cell_m, dt_s, duration_s))
    ours = min(runs, key=lambda r: r.wall_s)
    peer = min(peer_runs, key=lambda r: r.wall_s)
    dz = _interior(ours.model) - _interior(peer.model)

    knobs = QUICK_KNOBS if quick else tuple((c, d) for c in KNOB_CELLS_M for d in KNOB_DTS_S)
    finest = min(knobs)
    note(f"fill: knob sweep, {len(knobs)} settings ...")
    knob_runs = {
        k: ours if k == (cell_m, dt_s) else _best_unload(scenario, k[0], k[1], duration_s, repeats)
        for k in knobs
    }
    reference_ipm = _ipm(knob_runs[finest].model, scenario)
    knob_rows = []
    for (knob_cell, knob_dt), knob in knob_runs.items():
        err = _ipm(knob.model, scenario) - reference_ipm
        knob_rows.append(
            {
                "cell_m": knob_cell,
                "dt_s": knob_dt,
                "steps": round(duration_s / knob_dt),
                "wall_s": knob.wall_s,
                "cpu_s": knob.cpu_s,
                "realtime_factor": duration_s / knob.wall_s,
                "ipm_mae_m": float(np.nanmean(np.abs(err))),
                "ipm_max_abs_dz_m": float(np.nanmax(np.abs(err))),
                "spilled_bu": knob.model.spilled_m3 / BUSHEL_M3,
                "volume_error_rel": _volume_error_rel(knob.model),
            }
        )

    ours_pour_s = float(getattr(ours.model, "pour_s", 0.0))
    peer_pour_s = float(getattr(peer.model, "pour_s", 0.0))
    return {
        "benchmark": "fill",
        "quick": quick,
        "scenario": scenario.name,
        "cart": scenario.cart.name,
        "cell_m": cell_m,
        "dt_s": dt_s,
        "duration_s": duration_s,
        "steps": round(duration_s / dt_s),
        "flow_bu_s": scenario.unload.flow_bu_s,
        "warm_up_s": warm_s,
        "wall_s": ours.wall_s,
        "wall_s_runs": [r.wall_s for r in runs],
        "cpu_s": ours.cpu_s,
        "realtime_factor": duration_s / ours.wall_s,
        "straightforward_wall_s": peer.wall_s,
        "straightforward_wall_s_runs": [r.wall_s for r in peer_runs],
        "straightforward_cpu_s": peer.cpu_s,
        "straightforward_realtime_factor": duration_s / peer.wall_s,
        "speedup_vs_straightforward": peer.wall_s / ours.wall_s,
        "speedup_vs_straightforward_cpu": peer.cpu_s / ours.cpu_s,
        "pour_wall_s": ours_pour_s,
        "straightforward_pour_wall_s": peer_pour_s,
        "pour_speedup_vs_straightforward": peer_pour_s / ours_pour_s,
        "max_abs_dz_vs_straightforward_m": float(np.max(np.abs(dz))),
        "mae_vs_straightforward_m": float(np.mean(np.abs(dz))),
        "spilled_diff_vs_straightforward_m3": abs(ours.model.spilled_m3 - peer.model.spilled_m3),
        "poured_m3": ours.model.poured_m3,
        "in_cart_m3": ours.model.grain_volume_m3,
        "spilled_m3": ours.model.spilled_m3,
        "spilled_bu": ours.model.spilled_m3 / BUSHEL_M3,
        "volume_error_rel": _volume_error_rel(ours.model),
        "straightforward_volume_error_rel": _volume_error_rel(peer.model),
        "knob_reference": {"cell_m": finest[0], "dt_s": finest[1]},
        "knobs": knob_rows,
        "load_avg_1m_start": load_start,
        "load_avg_1m_end": os.getloadavg()[0],
    }


# -- reporting -----------------------------------------------------------------------------


def met(value: float, target: float, at_least: bool) -> str:
    """Whether ``value`` meets ``target`` (``at_least``: value ≥ target, else value ≤
    target): ``yes``, or ``no`` with the shortfall in percent of the target (at least) or
    the factor over it (at most)."""
    if value >= target if at_least else value <= target:
        return "yes"
    if at_least:
        return f"no: {100.0 * (1.0 - value / target):.0f} % short"
    return f"no: {value / target:.1f}× over"


_FIGURE_HEADERS = ("figure", "value", "target", "met")


def _figure_rows(r: dict[str, Any]) -> list[list[str]]:
    """(figure, value, target, met) rows of the headline table."""
    return [
        [
            "wall (CPU) time, our model (warm, best of runs)",
            f"{r['wall_s']:.3f} s ({r['cpu_s']:.3f} s)",
            "",
            "",
        ],
        [
            "real-time factor, our model",
            f"{r['realtime_factor']:.0f}×",
            f"≥ {TARGET_REALTIME_FACTOR:.0f}× (seed MATLAB: {SEED_REALTIME_FACTOR:.1f}×)",
            met(r["realtime_factor"], TARGET_REALTIME_FACTOR, at_least=True),
        ],
        [
            "wall (CPU) time, straightforward model (best of runs)",
            f"{r['straightforward_wall_s']:.2f} s ({r['straightforward_cpu_s']:.2f} s)",
            "",
            "",
        ],
        [
            "real-time factor, straightforward model",
            f"{r['straightforward_realtime_factor']:.1f}×",
            "",
            "",
        ],
        [
            "speedup over straightforward, whole step, wall (CPU)",
            f"{r['speedup_vs_straightforward']:.1f}× ({r['speedup_vs_straightforward_cpu']:.1f}×)",
            f"≥ {TARGET_SPEEDUP:.0f}×",
            met(r["speedup_vs_straightforward"], TARGET_SPEEDUP, at_least=True),
        ],
        [
            "speedup over straightforward, pour only (wall)",
            f"{r['pour_speedup_vs_straightforward']:.1f}×"
            f" ({r['pour_wall_s']:.3f} s vs {r['straightforward_pour_wall_s']:.2f} s)",
            "",
            "",
        ],
        [
            "heightmap difference to straightforward, max abs Δz / MAE",
            f"{r['max_abs_dz_vs_straightforward_m']:.1e} m / {r['mae_vs_straightforward_m']:.1e} m",
            "",
            "",
        ],
        [
            "spilled difference to straightforward",
            f"{r['spilled_diff_vs_straightforward_m3']:.1e} m³",
            "",
            "",
        ],
        [
            "poured / in cart / spilled",
            f"{r['poured_m3'] / BUSHEL_M3:.1f} / {r['in_cart_m3'] / BUSHEL_M3:.1f}"
            f" / {r['spilled_bu']:.1f} bu",
            "",
            "",
        ],
        [
            "mass balance: abs(poured − in cart − spilled) / poured",
            f"{r['volume_error_rel']:.1e}",
            f"≤ {TARGET_VOLUME_ERROR_REL:.0e}",
            met(r["volume_error_rel"], TARGET_VOLUME_ERROR_REL, at_least=False),
        ],
    ]


def _speedup_line(r: dict[str, Any]) -> str:
    """The speed-up against its target, in words."""
    speedup = r["speedup_vs_straightforward"]
    verdict = met(speedup, TARGET_SPEEDUP, at_least=True)
    outcome = "meets it" if verdict == "yes" else f"does not meet it ({verdict[4:]})"
    return (
        f"Speed-up over the straightforward model, whole step, wall: {speedup:.1f}× against "
        f"the target ≥ {TARGET_SPEEDUP:g}×: {outcome}."
    )


def _runs_line(r: dict[str, Any]) -> str:
    """Every timed run of both models, wall s."""
    ours = " / ".join(f"{w:.3f}" for w in r["wall_s_runs"])
    peer = " / ".join(f"{w:.2f}" for w in r["straightforward_wall_s_runs"])
    return f"Runs, wall s: our model {ours}; straightforward model {peer}."


def _knob_rows(r: dict[str, Any]) -> list[list[str]]:
    ref = r["knob_reference"]
    rows = []
    for k in r["knobs"]:
        is_ref = k["cell_m"] == ref["cell_m"] and k["dt_s"] == ref["dt_s"]
        rows.append(
            [
                f"{100 * k['cell_m']:g}",
                f"{k['dt_s']:g}",
                f"{k['steps']}",
                f"{k['wall_s']:.3f}",
                f"{k['cpu_s']:.3f}",
                f"{k['realtime_factor']:.0f}×",
                "reference" if is_ref else f"{100 * k['ipm_mae_m']:.2f}",
                "reference" if is_ref else f"{100 * k['ipm_max_abs_dz_m']:.2f}",
                f"{k['spilled_bu']:.1f}",
            ]
        )
    return rows


_KNOB_HEADERS = (
    "cell cm",
    "dt s",
    "steps",
    "wall s",
    "CPU s",
    "RTF",
    "IPM MAE cm",
    "IPM max abs Δz cm",
    "spilled bu",
)


def _unload_line(r: dict[str, Any]) -> str:
    return (
        f"{r['cart']} ({r['scenario']} scenario), cell {100 * r['cell_m']:g} cm, "
        f"dt {r['dt_s']:g} s, {r['flow_bu_s']:g} bu/s for {r['duration_s']:g} s "
        f"({r['steps']} steps){' — QUICK run' if r['quick'] else ''}"
    )


def _load_line(r: dict[str, Any]) -> str:
    return (
        f"1-minute load average {r['load_avg_1m_start']:.2f} at the start, "
        f"{r['load_avg_1m_end']:.2f} at the end: other work on the machine inflates wall "
        "times, not CPU times."
    )


def report_text(r: dict[str, Any], reporter: Reporter) -> str:
    """The console report of ``run()``'s figures."""
    ref = r["knob_reference"]
    return "\n".join(
        [
            f"fill benchmark: {_unload_line(r)}",
            f"our model timed warm: kernel compiled/loaded first ({r['warm_up_s']:.2f} s, "
            "not counted)",
            _load_line(r),
            "",
            reporter.table(_FIGURE_HEADERS, _figure_rows(r)),
            _speedup_line(r),
            _runs_line(r),
            "",
            f"knobs, error against cell {100 * ref['cell_m']:g} cm / dt {ref['dt_s']:g} s "
            "on the 32 × 18 IPM grid at the end of the unload:",
            reporter.table(_KNOB_HEADERS, _knob_rows(r)),
        ]
    )


def report_markdown(r: dict[str, Any], reporter: Reporter) -> str:
    """The body of the ``## fill`` section of RESULTS.md (under the header line that names
    the command and the machine)."""
    ref = r["knob_reference"]
    return "\n".join(
        [
            _load_line(r),
            "",
            f"Reference unload (seed 3.1.3): {_unload_line(r)}. Our model is timed warm "
            "(the numba kernel runs once first; compile time excluded); the straightforward "
            "model (`benchmark/fill_reference.py`: the same algorithm in plain Python and "
            "numpy, region grown with a deque, frontier in a heap, each cone's heights over "
            "the grid in one numpy expression, Δh by bisection) runs the same unload. Each "
            f"model ran {len(r['wall_s_runs'])} time(s), the two alternating; the figures are "
            "each model's best run. The seed's MATLAB ran it at "
            f"{SEED_REALTIME_FACTOR:.1f}× real time on an Intel Core i7-8700.",
            "",
            reporter.table(_FIGURE_HEADERS, _figure_rows(r)),
            "",
            _speedup_line(r),
            _runs_line(r),
            "",
            "### Knobs: cell size × time step",
            "",
            "Our model only. Error of the final surface against the finest setting "
            f"(cell {100 * ref['cell_m']:g} cm, dt {ref['dt_s']:g} s) on the 32 × 18 IPM "
            "grid; RTF = simulated / wall time. Each setting is the best of up to "
            f"{REPEATS} runs (repeated while they took under {KNOB_REPEAT_BUDGET_S:g} s); the "
            "reference setting's row is the headline run above.",
            "",
            reporter.table(_KNOB_HEADERS, _knob_rows(r)),
        ]
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options beyond the common ``--json``, ``--quick`` and ``--results``."""


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    """Run the benchmark and report it (text, then the JSON line; RESULTS.md section)."""
    figures = run(quick=args.quick, progress=reporter.progress)
    reporter.line(report_text(figures, reporter))
    reporter.write_results(args, "fill", report_markdown(figures, reporter))
    reporter.figures({**figures, "machine": reporter.machine()})
    return 0
