"""H∞ mixed-sensitivity movement controller for Machine Sync (seed section 4.1.2).

The controller K acts on the tracking error e = r − y of the relative position (m) and
outputs the control effort u, the adjusted desired location of Fig. 4.2 (m); the plant is
the Machine Sync small-nudge model G_S of Eq. 3.14 (``"ivt3"``, the nominal plant of the
seed's design). K minimises ‖[W_P S; W_U K S]‖∞ (Eq. 4.3-4.5) through
``control.mixsyn(G_S, w1=W_P, w2=W_U)``.

Weights (Fig. 4.5; the seed shows them only as plots, so the numbers here are chosen and
tuned until the seed's closed-loop figures hold, see :data:`PERFORMANCE_WEIGHT` and
:data:`EFFORT_WEIGHT`):

* W_P(s) = (s / M + ω_b) / (s + ω_b A): a large penalty 1/A at low frequency, falling
  to 1/M above the cut-off ω_b. γ < 1 gives |S(0)| < A, so A is the bound on the
  steady-state error of a step (0.2 % in the shipped design).
* W_U(s) = k (s / ω_z + 1) / (s / (r ω_z) + 1): a bounded effort penalty k at low
  frequency that rises by r above ω_z (the high-frequency cut-off of the allowed effort,
  "to prevent the abrupt change of the Machine Sync command").

Synthesis needs slycot (GPL, the optional ``synthesis`` extra), so it is imported only
inside the child process that :func:`synthesise` starts. The controller is shipped as data
(``ipm_eval/control/data/hinf_small_nudge.json``); :func:`hinf_controller` reads it and needs only
python-control. Regenerate the file with ``python -m ipm_eval.control.hinf --write``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import multiprocessing
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import scipy.signal

from scenes.machine_sync import PLANT_COEFFICIENTS

#: W_P = (s/M + ω_b) / (s + ω_b A), with the W_U below (all figures measured on the
#: continuous loop with G_S, or G_L where named):
#:
#: * ``cutoff_rad_s`` ω_b = 0.7: the seed's "cut-off frequency of 0.7 Hz" read as
#:   0.7 rad/s. With 0.7 Hz (4.4 rad/s) mixsyn reaches only γ ≈ 1.27, the crossover moves
#:   to 3.4 rad/s (seed: 0.49 rad/s) and the effort of an 0.8 m step peaks at 3.4 m.
#: * ``low_freq_gain`` A = 0.002 bounds the steady-state error, |S(0)| ≤ A γ ≈ 0.2 %:
#:   closed-loop DC gain 0.9980, a 0.8 m step ends 1.6 mm short. A = 0.03 leaves 2.9 %
#:   (DC gain 0.971, 2.3 cm short); A = 0.001 halves the error again but raises the G_L
#:   overshoot from 4.5 % to 4.6 %. The weight's pole ω_b A = 1.4e-3 rad/s becomes a
#:   pole of K, which stays stable and well scaled (state-matrix entries below 20).
#: * ``high_freq_gain_inv`` M = 1.05 (|S| ≤ 1.05 γ above ω_b): the 3 m G_L step
#:   overshoots by 4.5 % (seed: about 4 %); M = 1.2 gives 5.7 % and an 0.8 m step effort
#:   of 1.003 m, over the small-nudge limit; M = 1.0 needs γ = 1.02 > 1.
PERFORMANCE_WEIGHT: dict[str, float] = {
    "high_freq_gain_inv": 1.05,
    "cutoff_rad_s": 0.7,
    "low_freq_gain": 0.002,
}

#: W_U = k (s/ω_z + 1) / (s/(r ω_z) + 1): ``gain`` k = 0.05, ``corner_rad_s`` ω_z = 5 rad/s,
#: ``rise`` r = 10 (chosen and tuned with W_P, measured: the effort of an 0.8 m step peaks
#: at 0.90 m, under the 1 m small-nudge limit, with γ = 0.978; k = 0.3 lowers the peak to
#: 0.82 m but needs γ = 1.09 > 1 and overshoots the G_L step by 5.2 %).
EFFORT_WEIGHT: dict[str, float] = {"gain": 0.05, "corner_rad_s": 5.0, "rise": 10.0}

#: Default wall-clock limit of one synthesis, s (chosen: a successful mixsyn of this
#: order-4 problem takes well under a second; the child's imports take one or two).
SYNTHESIS_TIME_LIMIT_S = 60.0

#: Poles of K faster than this, rad/s, are residualised (:func:`residualise_fast_poles`;
#: chosen: 200× the top corner of W_U, 50 rad/s, and far above the 5 Hz control rate).
FAST_POLE_LIMIT_RAD_S = 1e4

#: Where the shipped controller lives, inside the package.
DATA_FILE = "hinf_small_nudge.json"

#: The command that regenerates :data:`DATA_FILE`.
REGENERATE_COMMAND = "python -m ipm_eval.control.hinf --write"

#: Format tag of the JSON document.
_FORMAT = "grainsim.hinf_controller"


class SynthesisError(RuntimeError):
    """H∞ synthesis failed; the message names the guard that tripped."""


@dataclass(frozen=True)
class SynthesisResult:
    """A synthesised controller.

    Attributes
    ----------
    controller : continuous ``control.StateSpace``, SISO, input e (m), output u (m).
    gamma : achieved ‖M‖∞ of Eq. 4.4 (< 1 means every weight spec is met).
    """

    controller: ct.StateSpace
    gamma: float


def machine_sync_plant(which: str = "small", plant: str = "ivt3") -> ct.TransferFunction:
    """G_S (``which="small"``, Eq. 3.14) or G_L (``"large"``, Eq. 3.13) as a transfer
    function from commanded to actual relative position (m/m)."""
    if plant not in PLANT_COEFFICIENTS:
        raise ValueError(f"`plant` must be one of {list(PLANT_COEFFICIENTS)}, got {plant!r}")
    if which not in ("small", "large"):
        raise ValueError(f"`which` must be 'small' or 'large', got {which!r}")
    num, den = PLANT_COEFFICIENTS[plant][which]
    return ct.tf(list(num), list(den))


def performance_weight(
    high_freq_gain_inv: float, cutoff_rad_s: float, low_freq_gain: float
) -> ct.TransferFunction:
    """W_P(s) = (s/M + ω_b) / (s + ω_b A) (Fig. 4.5b shape)."""
    m, wb, a = high_freq_gain_inv, cutoff_rad_s, low_freq_gain
    return ct.tf([1.0 / m, wb], [1.0, wb * a])


def effort_weight(gain: float, corner_rad_s: float, rise: float) -> ct.TransferFunction:
    """W_U(s) = k (s/ω_z + 1) / (s/(r ω_z) + 1) (Fig. 4.5a shape)."""
    k, wz, r = gain, corner_rad_s, rise
    return ct.tf([k / wz, k], [1.0 / (wz * r), 1.0])


def default_weights() -> tuple[ct.TransferFunction, ct.TransferFunction]:
    """(W_P, W_U) of the shipped design."""
    return performance_weight(**PERFORMANCE_WEIGHT), effort_weight(**EFFORT_WEIGHT)


def synthesise(
    plant: ct.LTI,
    w_p: ct.LTI | None,
    w_u: ct.LTI | None,
    *,
    time_limit_s: float = SYNTHESIS_TIME_LIMIT_S,
) -> SynthesisResult:
    """``control.mixsyn(plant, w1=w_p, w2=w_u)`` with guards against its known hangs.

    mixsyn (slycot's SB10AD γ iteration) never returns when w2 is missing or zero, or
    when no stabilising controller exists. Inputs are checked first; the synthesis then
    runs in a spawned child process that is killed after ``time_limit_s``.

    Raises
    ------
    SynthesisError
        Naming the guard: ``input check`` (missing or zero weight, non-SISO system),
        ``time limit`` (mixsyn did not return), ``slycot`` (slycot missing or raised), or
        ``closed-loop check`` (the returned K does not stabilise ``plant``).
    """
    for name, sys_ in (("plant", plant), ("w_p (w1)", w_p), ("w_u (w2)", w_u)):
        if sys_ is None:
            raise SynthesisError(
                f"input check: `{name}` is None; mixsyn hangs without it, refusing to call"
            )
        if not isinstance(sys_, ct.LTI) or sys_.ninputs != 1 or sys_.noutputs != 1:
            raise SynthesisError(f"input check: `{name}` must be a SISO control.LTI, got {sys_!r}")
        if sys_.isdtime(strict=True):
            raise SynthesisError(f"input check: `{name}` must be continuous-time")
    assert w_p is not None  # narrowed by the loop above
    assert w_u is not None
    for name, sys_ in (("w_p (w1)", w_p), ("w_u (w2)", w_u)):
        if not np.any(np.abs(np.asarray(ct.tf(sys_).num[0][0], dtype=float)) > 0.0):
            raise SynthesisError(f"input check: `{name}` is identically zero; mixsyn hangs")
    if not (time_limit_s > 0.0):
        raise ValueError(f"`time_limit_s` must be > 0 s, got {time_limit_s!r}")

    payload = {key: _ss_to_lists(ct.ss(s)) for key, s in (("g", plant), ("w1", w_p), ("w2", w_u))}
    ctx = multiprocessing.get_context("spawn")
    parent_end, child_end = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_mixsyn_child, args=(payload, child_end), daemon=True)
    proc.start()
    child_end.close()
    try:
        if not parent_end.poll(time_limit_s):
            raise SynthesisError(
                f"time limit: mixsyn did not return within {time_limit_s:g} s (it hangs "
                "when no stabilising controller exists for this plant and these weights)"
            )
        status, result = parent_end.recv()
    finally:
        parent_end.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
    if status != "ok":
        raise SynthesisError(f"slycot: {result}")
    k = residualise_fast_poles(ct.ss(*(np.array(result[key], dtype=float) for key in "ABCD")))
    gamma = float(result["gamma"])
    loop = ct.feedback(ct.ss(plant) * k, 1)
    if not np.isfinite(gamma) or np.any(np.real(ct.poles(loop)) >= 0.0):
        raise SynthesisError(
            f"closed-loop check: K does not stabilise the plant (gamma = {gamma!r})"
        )
    return SynthesisResult(k, gamma)


def residualise_fast_poles(
    k: ct.StateSpace, limit_rad_s: float = FAST_POLE_LIMIT_RAD_S
) -> ct.StateSpace:
    """K with every real pole faster than ``limit_rad_s`` replaced by its DC contribution.

    mixsyn returns K with one degenerate pole near −10⁸ rad/s (the γ iteration's
    regularisation of the biproper W_U) and state-space entries of 10⁸: harmless in
    continuous time, but Tustin maps it to z ≈ −1 and it ruins the conditioning. A partial
    fraction r / (s − p) with |p| ≫ ω becomes the constant −r / p (singular perturbation),
    which changes that term by a relative ω / |p| (about 10⁻⁶ at 100 rad/s here).
    """
    num = np.asarray(ct.tf(k).num[0][0], dtype=float)
    den = np.asarray(ct.tf(k).den[0][0], dtype=float)
    residues, poles, direct = scipy.signal.residue(num, den)
    fast = np.abs(poles) > limit_rad_s
    if not np.any(fast):
        return k
    if np.any(np.abs(np.imag(poles[fast])) > 0.0):
        raise SynthesisError(f"closed-loop check: fast complex poles {poles[fast]} in K")
    d = (float(np.real(direct[0])) if len(direct) else 0.0) - float(
        np.real(np.sum(residues[fast] / poles[fast]))
    )
    new_num, new_den = scipy.signal.invres(residues[~fast], poles[~fast], [d])
    return ct.ss(ct.tf(np.real(new_num), np.real(new_den)))


def _ss_to_lists(sys_: ct.StateSpace) -> dict[str, list[list[float]]]:
    return {key: np.asarray(getattr(sys_, key), float).tolist() for key in "ABCD"}


def _mixsyn_child(payload: dict[str, dict[str, list[list[float]]]], conn: Any) -> None:
    """Run in the spawned child: mixsyn, then send ("ok", {A, B, C, D, gamma}) or
    ("error", message)."""
    try:
        import slycot  # noqa: F401  (GPL optional extra; imported only here)
    except ImportError as exc:
        conn.send(("error", f"slycot is not installed ({exc}); pip install 'grainsim[synthesis]'"))
        return
    try:
        g, w1, w2 = (ct.ss(*(np.array(payload[k][m]) for m in "ABCD")) for k in ("g", "w1", "w2"))
        with warnings.catch_warnings():
            # python-control 0.10.2's augw() (inside mixsyn) calls its own deprecated
            # connect(); nothing we can change from here.
            warnings.filterwarnings(
                "ignore", message=r"connect\(\) is deprecated", category=FutureWarning
            )
            k, _, info = ct.mixsyn(g, w1=w1, w2=w2)
        doc: dict[str, Any] = _ss_to_lists(k)
        doc["gamma"] = float(info[0])
        conn.send(("ok", doc))
    except Exception as exc:  # reported to the parent, which raises SynthesisError
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def design_document(result: SynthesisResult) -> dict[str, Any]:
    """The JSON document of a synthesised controller (see :func:`write_design`)."""
    w_p, w_u = default_weights()
    k = result.controller

    def tf_doc(w: ct.TransferFunction) -> dict[str, list[float]]:
        return {"num": [float(v) for v in w.num[0][0]], "den": [float(v) for v in w.den[0][0]]}

    return {
        "format": _FORMAT,
        "version": 1,
        "description": "H-infinity mixed-sensitivity movement controller, seed section 4.1.2; "
        "input tracking error (m), output adjusted desired location (m); continuous time",
        "plant": {"name": "ivt3", "which": "small", **tf_doc(machine_sync_plant())},
        "w_p": {**PERFORMANCE_WEIGHT, **tf_doc(w_p)},
        "w_u": {**EFFORT_WEIGHT, **tf_doc(w_u)},
        "A": np.asarray(k.A, float).tolist(),
        "B": np.asarray(k.B, float).tolist(),
        "C": np.asarray(k.C, float).tolist(),
        "D": np.asarray(k.D, float).tolist(),
        "gamma": result.gamma,
        "python_control_version": importlib.metadata.version("control"),
        "slycot_version": importlib.metadata.version("slycot"),
        "regenerate": REGENERATE_COMMAND,
    }


def data_path() -> Path:
    """Path of the shipped controller JSON inside the installed package."""
    return Path(str(resources.files("ipm_eval.control") / "data" / DATA_FILE))


def write_design(path: Path | None = None, *, time_limit_s: float = SYNTHESIS_TIME_LIMIT_S) -> Path:
    """Synthesise the default design and write its JSON document (needs slycot)."""
    w_p, w_u = default_weights()
    result = synthesise(machine_sync_plant(), w_p, w_u, time_limit_s=time_limit_s)
    out = data_path() if path is None else Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(design_document(result), indent=2) + "\n", encoding="utf-8")
    return out


def load_design(path: Path | None = None) -> dict[str, Any]:
    """The shipped (or given) controller JSON document, header checked."""
    src = data_path() if path is None else Path(path)
    doc = json.loads(src.read_text(encoding="utf-8"))
    if doc.get("format") != _FORMAT or doc.get("version") != 1:
        raise ValueError(
            f"{src}: expected format {_FORMAT!r} version 1, got "
            f"{doc.get('format')!r} version {doc.get('version')!r}"
        )
    return doc


def hinf_controller(path: Path | None = None) -> ct.StateSpace:
    """The shipped H∞ controller K as a continuous ``control.StateSpace`` (no slycot).

    Input: tracking error of the relative position, m; output: adjusted desired location
    (control effort u of Fig. 4.3), m.
    """
    doc = load_design(path)
    return ct.ss(*(np.array(doc[key], dtype=float) for key in "ABCD"))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ipm_eval.control.hinf --write [PATH]``: re-synthesise and write the JSON."""
    parser = argparse.ArgumentParser(prog="python -m ipm_eval.control.hinf", description=__doc__)
    parser.add_argument("--write", action="store_true", help="synthesise and write the JSON")
    parser.add_argument("--out", type=Path, default=None, help="target path (default: package)")
    parser.add_argument("--time-limit", type=float, default=SYNTHESIS_TIME_LIMIT_S)
    args = parser.parse_args(argv)
    if not args.write:
        parser.print_help()
        return 2
    write_design(args.out, time_limit_s=args.time_limit)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
