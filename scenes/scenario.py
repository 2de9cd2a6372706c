"""Scenario files: YAML that composes presets and overrides any field.

A scenario file names only what it changes. Every top-level section it leaves out takes
the value of the scenario it ``extends`` (the ``default`` preset unless it says
otherwise). A section may be

- a preset name: ``cart: brandt_1020xr``;
- a preset with overrides: ``cart: {preset: brandt_1020xr, depth_m: 2.0}``;
- overrides of the base scenario's section: ``cart: {depth_m: 2.0, floor: flat}``.

Everything is validated against the spec dataclasses: unknown keys (with a did-you-mean),
wrong types and out-of-range values raise :class:`ScenarioError`, whose one-line message
names the file, the key path, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from scenes.fill_model import CELL_RANGE_M, GrainFillModel
from scenes.heightmap import Heightmap
from scenes.operation import ControllerSpec, PerceptionSpec
from scenes.specs import CartSpec, CombineSpec, FloorSpec, GrainSpec, TractorSpec, bounds
from scenes.suggest import did_you_mean
from scenes.unload import AugerPath
from scenes.world import (
    CameraSpec,
    DustSpec,
    LidarMountSpec,
    LightingSpec,
    Timeline,
    WorldState,
)

PRESET_DIR = Path(__file__).parent / "presets"
#: Spec sections that can name a preset from ``presets/<section>/``.
PRESET_SECTIONS = ("cart", "combine", "tractor", "grain", "lighting")
#: Keys a preset or scenario file may carry that are not part of the spec.
_META_KEYS = ("summary",)


class ScenarioError(ValueError):
    """A scenario or preset file that does not validate; the message is one line."""


@dataclass(frozen=True)
class InitialFill:
    """The grain in the cart at t = 0.

    ``empty``: none. ``level``: a flat surface at ``level_m`` above the lowest floor point
    (cart frame z). ``heightmap``: a ``.npz`` file (path relative to the scenario file)
    with arrays ``z`` (nx, ny) m, ``origin_xy_m`` (2,) and ``cell_xy_m`` (2,) m.
    """

    kind: Literal["empty", "level", "heightmap"] = "empty"
    level_m: float = field(default=0.0, metadata=bounds(0.0, 10.0, unit="m"))
    path: str = ""


@dataclass(frozen=True)
class FillSettings:
    """Grain fill model knobs (the speed/accuracy trade of ``python -m benchmark fill``)."""

    cell_m: float = field(default=0.085, metadata=bounds(*CELL_RANGE_M, unit="m"))
    dt_s: float = field(default=0.2, metadata=bounds(0.0, 10.0, lo_open=True, unit="s"))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``source`` is the file it was read from."""

    name: str = "default"
    description: str = ""
    seed: int = field(default=0, metadata=bounds(0, 2**63 - 1))
    duration_s: float = field(default=384.0, metadata=bounds(0.0, 1e6, lo_open=True, unit="s"))
    cart: CartSpec = field(default_factory=CartSpec)
    combine: CombineSpec = field(default_factory=CombineSpec)
    tractor: TractorSpec = field(default_factory=TractorSpec)
    grain: GrainSpec = field(default_factory=GrainSpec)
    initial_fill: InitialFill = field(default_factory=InitialFill)
    fill: FillSettings = field(default_factory=FillSettings)
    unload: AugerPath = field(default_factory=AugerPath)
    ground_speed_mps: float = field(default=1.788, metadata=bounds(0.0, 10.0, unit="m/s"))
    lighting: LightingSpec = field(default_factory=LightingSpec)
    dust: DustSpec = field(default_factory=DustSpec)
    cameras: tuple[CameraSpec, ...] = ()
    lidars: tuple[LidarMountSpec, ...] = ()
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    perception: PerceptionSpec = field(default_factory=PerceptionSpec)
    #: The file the scenario was read from (set by :func:`load_scenario`, not a file key).
    source: str = field(default="", metadata={"in_file": False})

    def camera(self, name: str | None = None) -> CameraSpec:
        """The camera called ``name`` (the first camera when None)."""
        if not self.cameras:
            raise ScenarioError(f"{self.source or '<scenario>'}: cameras: the scenario has none")
        if name is None:
            return self.cameras[0]
        for cam in self.cameras:
            if cam.name == name:
                return cam
        names = [c.name for c in self.cameras]
        did = did_you_mean(name, names)
        raise ScenarioError(
            f"{self.source or '<scenario>'}: no camera named {name!r} "
            f"(cameras: {', '.join(names)}){did}"
        )

    def world_at(self, t_s: float) -> WorldState:
        """The world at ``t_s`` (runs the plants from t = 0; use :class:`Timeline` for a
        sequence of times)."""
        return Timeline(self).world_at(t_s)

    def fill_model(
        self, cell_m: float | None = None, jostle_sigma_m: float | None = None
    ) -> GrainFillModel:
        """A grain fill model of this scenario's cart, grain and combine stream, holding
        the initial fill."""
        model = GrainFillModel(
            self.cart,
            self.grain,
            cell_m=self.fill.cell_m if cell_m is None else cell_m,
            jostle_sigma_m=jostle_sigma_m,
            exit_velocity_mps=self.combine.exit_velocity_cart_mps(),
        )
        model.reset(self.initial_heightmap(model))
        return model

    def initial_heightmap(self, model: GrainFillModel) -> Heightmap | None:
        """The initial fill as a heightmap on ``model``'s grid (None when empty)."""
        fill = self.initial_fill
        if fill.kind == "empty":
            return None
        if fill.kind == "level":
            floor = model.floor
            z = np.maximum(floor.z, np.float32(fill.level_m))
            return Heightmap(floor.origin_xy_m, floor.cell_xy_m, z, floor.valid)
        path = Path(self.source).parent / fill.path if self.source else Path(fill.path)
        try:
            with np.load(path) as data:
                z = np.asarray(data["z"], dtype=np.float32)
                origin = tuple(float(v) for v in data["origin_xy_m"])
                cell = tuple(float(v) for v in data["cell_xy_m"])
        except (OSError, KeyError, ValueError) as exc:
            raise ScenarioError(
                f"{self.source or '<scenario>'}: initial_fill.path: cannot read heightmap "
                f"{str(path)!r} ({exc}); expected an .npz with z, origin_xy_m, cell_xy_m"
            ) from exc
        return Heightmap(origin, cell, z, np.isfinite(z))  # type: ignore[arg-type]


# -- files ---------------------------------------------------------------------------------


def preset_names(section: str | None = None) -> list[str]:
    """Names of the scenario presets, or of one spec section's presets."""
    folder = PRESET_DIR if section is None else PRESET_DIR / section
    return sorted(p.stem for p in folder.glob("*.yaml"))


def section_preset(section: str, name: str) -> Any:
    """The spec of one section preset (e.g. ``section_preset("lighting", "night")`` →
    :class:`LightingSpec`), validated as a scenario would be; ScenarioError when unknown."""
    if section not in PRESET_SECTIONS:
        raise ScenarioError(
            f"preset section {section!r}: unknown (allowed: {', '.join(PRESET_SECTIONS)})"
        )
    raw, source = _preset_section(section, name, section, "<preset>")
    merged = _Merged()
    merged.sources[""] = source
    hints = typing.get_type_hints(Scenario)
    return _build(hints[section], raw, f"{section}.", merged)


def preset_summary(section: str | None, name: str) -> str:
    """The one-line ``summary`` of a preset file."""
    folder = PRESET_DIR if section is None else PRESET_DIR / section
    raw = _read_yaml(folder / f"{name}.yaml")
    return str(raw.get("summary", ""))


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read file ({exc.strerror})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{path}: the top level must be a mapping of sections, got {type(data).__name__}"
        )
    return data


def _resolve_path(path_or_name: str | Path) -> Path:
    path = Path(path_or_name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ScenarioError(f"{path}: no such scenario file")
        return path
    name = str(path_or_name)
    candidate = PRESET_DIR / f"{name}.yaml"
    if candidate.is_file():
        return candidate
    names = preset_names()
    did = did_you_mean(name, names)
    raise ScenarioError(
        f"{name}: neither a scenario file nor a scenario preset (presets: {', '.join(names)}){did}"
    )


class _Merged:
    """A merged raw mapping plus, for every key path, the file that set it."""

    def __init__(self) -> None:
        self.data: dict[str, Any] = {}
        self.sources: dict[str, str] = {}

    def source_of(self, key_path: str) -> str:
        parts = key_path.split(".")
        while parts:
            found = self.sources.get(".".join(parts))
            if found:
                return found
            parts.pop()
        return self.sources.get("", "<scenario>")


def _overlay(
    target: dict[str, Any],
    patch: Mapping[str, Any],
    prefix: str,
    source: str,
    sources: dict[str, str],
) -> None:
    """Deep-merge ``patch`` into ``target``, recording the source of every key set."""
    for key, value in patch.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and isinstance(target.get(key), dict):
            _overlay(target[key], value, f"{path}.", source, sources)
        else:
            target[key] = _deep_copy(value)
            for stale in [p for p in sources if p.startswith(f"{path}.")]:
                del sources[stale]
        sources[path] = source


def _deep_copy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v) for v in value]
    return value


def _preset_section(section: str, name: Any, where: str, source: str) -> tuple[dict, str]:
    names = preset_names(section)
    if not isinstance(name, str) or name not in names:
        did = did_you_mean(name, names)
        raise ScenarioError(
            f"{source}: {where} = {name!r}: unknown {section} preset "
            f"(allowed: {', '.join(names)}){did}"
        )
    path = PRESET_DIR / section / f"{name}.yaml"
    raw = _read_yaml(path)
    for key in _META_KEYS:
        raw.pop(key, None)
    return raw, str(path)


def _merge_file(path: Path, merged: _Merged, chain: tuple[Path, ...]) -> None:
    raw = _read_yaml(path)
    source = str(path)
    if path.resolve() in chain:
        raise ScenarioError(f"{path}: extends: circular chain of scenario files")
    is_default = path.resolve() == (PRESET_DIR / "default.yaml").resolve()
    base = raw.pop("extends", None if is_default else "default")
    for key in _META_KEYS:
        raw.pop(key, None)
    if base is not None:
        if not isinstance(base, str):
            raise ScenarioError(f"{path}: extends = {base!r}: must be a scenario name or path")
        base_path = _resolve_relative(base, path)
        _merge_file(base_path, merged, (*chain, path.resolve()))
    if not merged.sources:
        merged.sources[""] = source
    for key, value in raw.items():
        if key in PRESET_SECTIONS and (
            isinstance(value, str) or (isinstance(value, Mapping) and "preset" in value)
        ):
            name = value if isinstance(value, str) else value["preset"]
            preset_raw, preset_source = _preset_section(key, name, key, source)
            for stale in [p for p in merged.sources if p == key or p.startswith(f"{key}.")]:
                del merged.sources[stale]
            merged.data[key] = {}
            _overlay(merged.data[key], preset_raw, f"{key}.", preset_source, merged.sources)
            merged.sources[key] = preset_source
            if isinstance(value, Mapping):
                overrides = {k: v for k, v in value.items() if k != "preset"}
                _overlay(merged.data[key], overrides, f"{key}.", source, merged.sources)
        elif key in PRESET_SECTIONS and isinstance(value, Mapping) and "name" not in value:
            section = merged.data.get(key)
            if isinstance(section, dict) and "name" in section:
                section["name"] = f"{section['name']} (modified)"
            _overlay(merged.data, {key: value}, "", source, merged.sources)
        else:
            _overlay(merged.data, {key: value}, "", source, merged.sources)


def _resolve_relative(name: str, relative_to: Path) -> Path:
    candidate = relative_to.parent / name
    if name.endswith((".yaml", ".yml")) and candidate.is_file():
        return candidate
    return _resolve_path(name)


def load_scenario(path_or_preset_name: str | Path) -> Scenario:
    """Read, compose and validate a scenario file or scenario preset.

    Raises :class:`ScenarioError` (one line: file, key path, value, what is allowed).
    """
    path = _resolve_path(path_or_preset_name)
    merged = _Merged()
    _merge_file(path, merged, ())
    scenario = _build(Scenario, merged.data, "", merged)
    return dataclasses.replace(scenario, source=str(path))


# -- validation ----------------------------------------------------------------------------


def _fail(merged: _Merged, key_path: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ScenarioError(f"{merged.source_of(key_path)}: {key_path} = {value!r}: {allowed}")


def _build(cls: type, raw: Any, prefix: str, merged: _Merged) -> Any:
    where = prefix.rstrip(".") or "<top level>"
    if isinstance(raw, str) and cls is FloorSpec:
        raw = {"kind": raw}
    if not isinstance(raw, Mapping):
        _fail(merged, where, raw, f"expected a mapping of {cls.__name__} fields")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("in_file", True)}
    for key in raw:
        if key not in fields:
            did = did_you_mean(key, fields)
            allowed = ", ".join(fields)
            _fail(merged, f"{prefix}{key}", raw[key], f"unknown key (allowed: {allowed}){did}")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        if name in raw:
            values[name] = _convert(hints[name], raw[name], f, f"{prefix}{name}", merged)
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:
        _fail(merged, where, dict(raw), str(exc))


def _convert(tp: Any, value: Any, f: dataclasses.Field, key_path: str, merged: _Merged) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, f"{key_path}.", merged)  # type: ignore[arg-type]
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            did = did_you_mean(value, choices)
            _fail(merged, key_path, value, f"must be one of {', '.join(map(str, choices))}{did}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, f, key_path, merged)
    if tp is str:
        if not isinstance(value, str):
            _fail(merged, key_path, value, "must be a string")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            _fail(merged, key_path, value, "must be true or false")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            _fail(merged, key_path, value, f"must be a number{_range_text(f)}")
        if tp is int and not float(value).is_integer():
            _fail(merged, key_path, value, f"must be an integer{_range_text(f)}")
        number = tp(value)
        if not np.isfinite(number) or not _in_bounds(f, number):
            _fail(merged, key_path, value, f"must be a finite number{_range_text(f)}")
        return number
    if origin is tuple:
        return _convert_tuple(tp, value, f, key_path, merged)
    raise TypeError(f"unsupported field type {tp!r} at {key_path}")


def _convert_tuple(
    tp: Any, value: Any, f: dataclasses.Field, key_path: str, merged: _Merged
) -> tuple:
    args = typing.get_args(tp)
    if not isinstance(value, list | tuple):
        _fail(merged, key_path, value, "must be a list")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(
            _convert(args[0], v, f, f"{key_path}[{i}]", merged) for i, v in enumerate(value)
        )
    if len(value) != len(args):
        _fail(merged, key_path, value, f"must be a list of {len(args)} values")
    return tuple(
        _convert(a, v, _NO_BOUNDS, f"{key_path}[{i}]", merged)
        for i, (a, v) in enumerate(zip(args, value, strict=True))
    )


_NO_BOUNDS: dataclasses.Field = dataclasses.field()


def _in_bounds(f: dataclasses.Field, number: float) -> bool:
    spec = f.metadata.get("bounds") if f.metadata else None
    if spec is None:
        return True
    lo, hi, lo_open = spec
    return (number > lo if lo_open else number >= lo) and number <= hi


def _range_text(f: dataclasses.Field) -> str:
    spec = f.metadata.get("bounds") if f.metadata else None
    if spec is None:
        return ""
    lo, hi, lo_open = spec
    unit = f.metadata.get("unit", "")
    unit_text = f" {unit}" if unit else ""
    return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}]{unit_text}"
