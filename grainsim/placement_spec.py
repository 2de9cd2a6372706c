"""Candidates of a camera placement study: the default grid and the ``--mounts`` YAML
file (``grid``, ``random``, ``mounts`` sections; see :mod:`grainsim.placement_study`).

Validation is strict and happens before anything is rendered: an unknown key, a value
of the wrong type or outside the :class:`scenes.world.MountSpec` field's range, a repeated
name or mount raise :class:`grainsim.errors.InputError` with one line naming the file, the
key path, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grainsim.errors import InputError, shown
from scenes.suggest import did_you_mean
from scenes.world import MountSpec

#: The default auger grid (chosen: seed Fig. 3.36–3.38 — linear positions from near the
#: pivot to near the boot, radial positions lower left / underneath / lower right, and the
#: view trimmed toward the boot around the default scenario's 24°).
DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "along_tube": (0.3, 0.5, 0.7, 0.9),
    "radial_deg": (-20.0, 0.0, 20.0),
    "pitch_deg": (12.0, 24.0, 36.0),
}
#: Combine-body candidates, combine frame (chosen: above the left edge of the cab roof and
#: on a 0.8 m mast at the grain tank's left edge, of the 4 m tall, 3.5 m wide built-in combine of
#: render.vehicles; looking left at the cart, ≈ 7 m out, and down at its floor).
DEFAULT_COMBINE_MOUNTS: tuple[tuple[str, MountSpec], ...] = (
    (
        "combine cab roof",
        MountSpec("combine", xyz_m=(1.2, 1.0, 4.15), yaw_deg=100.0, pitch_deg=25.0),
    ),
    (
        "combine tank mast",
        MountSpec("combine", xyz_m=(-2.0, 1.7, 4.4), yaw_deg=90.0, pitch_deg=25.0),
    ),
)
#: Most candidates a study may hold (chosen: 500 × 4 states × 2 conditions is ~30 min at
#: 640 × 360 on 2 cores, measured 2.2 frames/s).
MAX_PLACEMENTS = 500
#: Parameters a grid or random section may vary, per mount kind.
KIND_PARAMS: dict[str, tuple[str, ...]] = {
    "auger": ("along_tube", "radial_deg", "pitch_deg", "yaw_deg", "roll_deg"),
    "combine": ("xyz_m", "yaw_deg", "pitch_deg", "roll_deg"),
}
_SPEC_SECTIONS = ("grid", "random", "mounts")
_RANDOM_KEYS = ("n", "seed", "kind", "ranges")
_MOUNT_FIELDS = {f.name: f for f in dataclasses.fields(MountSpec)}
_MOUNT_KINDS: tuple[str, ...] = typing.get_args(typing.get_type_hints(MountSpec)["kind"])


@dataclass(frozen=True)
class Placement:
    """One candidate: its name (unique in a study) and mount."""

    name: str
    mount: MountSpec

    @property
    def family(self) -> str:
        """``"auger"`` or ``"combine body"`` (or the mount kind for cart/world mounts)."""
        return "combine body" if self.mount.kind == "combine" else self.mount.kind


# -- the mounts spec --------------------------------------------------------------------------


class _Spec:
    """Validation context: the file name, for one-line errors."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, value: Any, allowed: str) -> typing.NoReturn:
        raise InputError("", f"{shown(self.source)}: {key} = {value!r}: {allowed}")

    def mapping(self, value: Any, key: str, allowed: Sequence[str]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(key, value, f"expected a mapping with keys {', '.join(allowed)}")
        for k in value:
            if k not in allowed:
                did = did_you_mean(k, allowed)
                where = f"{key}.{k}" if key else str(k)
                self.fail(where, value[k], f"unknown key (allowed: {', '.join(allowed)}){did}")
        return value

    def number(self, value: Any, key: str, field_name: str) -> float:
        lo, hi = _bounds(field_name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(key, value, f"must be a number in [{lo:g}, {hi:g}]{_unit(field_name)}")
        if not (math.isfinite(value) and lo <= value <= hi):
            self.fail(key, value, f"must be a finite number in [{lo:g}, {hi:g}]{_unit(field_name)}")
        return float(value)

    def xyz(self, value: Any, key: str) -> tuple[float, float, float]:
        if (
            not isinstance(value, list | tuple)
            or len(value) != 3
            or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            )
        ):
            self.fail(key, value, "must be a list of 3 finite numbers [x, y, z] in m")
        x, y, z = (float(v) for v in value)
        return (x, y, z)

    def param(self, value: Any, key: str, name: str) -> Any:
        return self.xyz(value, key) if name == "xyz_m" else self.number(value, key, name)

    def values(self, value: Any, key: str, name: str) -> list[Any]:
        """A grid entry: a list of values (a scalar, or for xyz_m one triple, is one)."""
        if name == "xyz_m":
            if isinstance(value, list | tuple) and value and isinstance(value[0], list | tuple):
                items = list(value)
            else:
                items = [value]
        else:
            items = list(value) if isinstance(value, list | tuple) else [value]
        if not items:
            self.fail(key, value, "must be a non-empty list")
        return [self.param(v, f"{key}[{i}]", name) for i, v in enumerate(items)]


def _bounds(field_name: str) -> tuple[float, float]:
    spec = _MOUNT_FIELDS[field_name].metadata.get("bounds")
    return (-math.inf, math.inf) if spec is None else (float(spec[0]), float(spec[1]))


def _unit(field_name: str) -> str:
    unit = _MOUNT_FIELDS[field_name].metadata.get("unit", "")
    return f" {unit}" if unit else ""


def mount_name(mount: MountSpec) -> str:
    """A readable, unique-per-mount name, e.g. ``auger t0.70 r+0 p+24``."""

    def trims() -> str:
        extra = [f"y{mount.yaw_deg:+g}" if mount.yaw_deg else ""]
        extra.append(f"R{mount.roll_deg:+g}" if mount.roll_deg else "")
        return "".join(f" {e}" for e in extra if e)

    if mount.kind == "auger":
        return (
            f"auger t{mount.along_tube:.2f} r{mount.radial_deg:+g} p{mount.pitch_deg:+g}" + trims()
        )
    x, y, z = mount.xyz_m
    return f"{mount.kind} at {x:g}/{y:g}/{z:g} y{mount.yaw_deg:+g} p{mount.pitch_deg:+g}" + (
        f" R{mount.roll_deg:+g}" if mount.roll_deg else ""
    )


def default_placements() -> list[Placement]:
    """:data:`DEFAULT_GRID` on the auger (along the tube, then radial, then pitch) and
    :data:`DEFAULT_COMBINE_MOUNTS`."""
    out = [
        Placement(mount_name(m), m)
        for m in (
            MountSpec("auger", along_tube=a, radial_deg=r, pitch_deg=p)
            for a, r, p in itertools.product(*DEFAULT_GRID.values())
        )
    ]
    return out + [Placement(name, m) for name, m in DEFAULT_COMBINE_MOUNTS]


def _grid(spec: _Spec, raw: Any) -> list[Placement]:
    kinds = spec.mapping(raw, "grid", tuple(KIND_PARAMS))
    out: list[Placement] = []
    for kind, params in kinds.items():
        key = f"grid.{kind}"
        spec.mapping(params, key, KIND_PARAMS[kind])
        names = [p for p in KIND_PARAMS[kind] if p in params]
        lists = [spec.values(params[p], f"{key}.{p}", p) for p in names]
        for combo in itertools.product(*lists):
            m = MountSpec(kind, **dict(zip(names, combo, strict=True)))  # type: ignore[arg-type]
            out.append(Placement(mount_name(m), m))
    return out


def _range(spec: _Spec, value: Any, key: str, name: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        lo, hi = _bounds(name)
        spec.fail(key, value, f"must be a range [lo, hi] within [{lo:g}, {hi:g}]{_unit(name)}")
    a = spec.number(value[0], f"{key}[0]", name)
    b = spec.number(value[1], f"{key}[1]", name)
    if a > b:
        spec.fail(key, value, "must be a range [lo, hi] with lo <= hi")
    return a, b


def _random(spec: _Spec, raw: Any) -> list[Placement]:
    r = spec.mapping(raw, "random", _RANDOM_KEYS)
    for key in ("n", "seed", "ranges"):
        if key not in r:
            spec.fail(f"random.{key}", None, "required")
    n, seed = r["n"], r["seed"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_PLACEMENTS:
        spec.fail("random.n", n, f"must be an integer in [1, {MAX_PLACEMENTS}]")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        spec.fail("random.seed", seed, "must be an integer in [0, 2**63)")
    kind = r.get("kind", "auger")
    if kind not in KIND_PARAMS:
        spec.fail("random.kind", kind, f"must be one of {', '.join(KIND_PARAMS)}")
    ranges = spec.mapping(r["ranges"], "random.ranges", KIND_PARAMS[kind])
    parsed: dict[str, Any] = {}
    for name in KIND_PARAMS[kind]:
        if name not in ranges:
            continue
        key = f"random.ranges.{name}"
        if name == "xyz_m":
            v = ranges[name]
            if not isinstance(v, list | tuple) or len(v) != 3:
                spec.fail(
                    key, v, "must be three ranges [[x_lo, x_hi], [y_lo, y_hi], [z_lo, z_hi]] m"
                )
            parsed[name] = [_xyz_range(spec, v[i], f"{key}[{i}]") for i in range(3)]
        else:
            parsed[name] = _range(spec, ranges[name], key, name)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    draws: dict[str, Any] = {}
    for name, rg in parsed.items():  # KIND_PARAMS order: the draws do not depend on YAML order
        if name == "xyz_m":
            cols = [rng.uniform(lo, hi, n) for lo, hi in rg]
            draws[name] = [tuple(round(float(c[k]), 4) for c in cols) for k in range(n)]
        else:
            draws[name] = [round(float(v), 4) for v in rng.uniform(rg[0], rg[1], n)]
    out = []
    for k in range(n):
        m = MountSpec(kind, **{name: vals[k] for name, vals in draws.items()})
        out.append(Placement(mount_name(m), m))
    return out


def _xyz_range(spec: _Spec, value: Any, key: str) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
        or value[0] > value[1]
    ):
        spec.fail(key, value, "must be a range [lo, hi] of finite numbers, m, lo <= hi")
    return float(value[0]), float(value[1])


def _explicit(spec: _Spec, raw: Any) -> list[Placement]:
    if not isinstance(raw, list) or not raw:
        spec.fail("mounts", raw, "must be a non-empty list of mounts")
    allowed = ("name", *_MOUNT_FIELDS)
    out = []
    for i, entry in enumerate(raw):
        key = f"mounts[{i}]"
        spec.mapping(entry, key, allowed)
        kind = entry.get("kind", "auger")
        if kind not in _MOUNT_KINDS:
            spec.fail(f"{key}.kind", kind, f"must be one of {', '.join(_MOUNT_KINDS)}")
        values: dict[str, Any] = {}
        for name in _MOUNT_FIELDS:
            if name != "kind" and name in entry:
                values[name] = spec.param(entry[name], f"{key}.{name}", name)
        m = MountSpec(kind, **values)
        name = entry.get("name", mount_name(m))
        if not isinstance(name, str) or not name.strip():
            spec.fail(f"{key}.name", name, "must be a non-empty string")
        out.append(Placement(name.strip(), m))
    return out


def load_mounts(path: str | Path) -> list[Placement]:
    """The candidates of a ``--mounts`` YAML file (module docstring), in file order:
    ``grid``, then ``random``, then ``mounts``. Raises InputError (one line naming the
    file, the key, the value and what is allowed) for an unreadable file, an unknown key,
    a bad value, a duplicate name or mount, or more than :data:`MAX_PLACEMENTS`."""
    import yaml

    p = Path(path)
    spec = _Spec(str(p))
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError("path", f" {shown(p)}: cannot read file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError("", f"{shown(p)}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, Mapping) or not data:
        raise InputError(
            "",
            f"{shown(p)}: the top level must be a mapping with any of {', '.join(_SPEC_SECTIONS)}, "
            f"got {data!r}",
        )
    spec.mapping(data, "", _SPEC_SECTIONS)
    out: list[Placement] = []
    if "grid" in data:
        out += _grid(spec, data["grid"])
    if "random" in data:
        out += _random(spec, data["random"])
    if "mounts" in data:
        out += _explicit(spec, data["mounts"])
    check_placements(out, str(p))
    return out


def check_placements(placements: Sequence[Placement], source: str) -> None:
    """InputError when the list is empty, too long, or repeats a name or a mount."""
    if not placements:
        raise InputError("", f"{shown(source)}: no placements")
    if len(placements) > MAX_PLACEMENTS:
        raise InputError(
            "", f"{shown(source)}: {len(placements)} placements: at most {MAX_PLACEMENTS} allowed"
        )
    names: dict[str, int] = {}
    mounts: dict[MountSpec, str] = {}
    for p in placements:
        if p.name in names:
            raise InputError(
                "",
                f"{shown(source)}: placement name {p.name!r} appears twice; names must be unique",
            )
        if p.mount in mounts:
            raise InputError(
                "",
                f"{shown(source)}: placement {p.name!r} has the same mount as {mounts[p.mount]!r}",
            )
        names[p.name] = 1
        mounts[p.mount] = p.name
