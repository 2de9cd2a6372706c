"""Scenario files: YAML that composes presets and overrides any field.

A scenario file names only what it changes. Every top-level section it leaves out takes
the value of the scenario it ``extends`` (the ``default`` preset unless it says
otherwise). A section may be

- a preset name: ``cart: brandt_1020xr``;
- a preset with overrides: ``cart: {preset: brandt_1020xr, depth_m: 2.0}``;
- overrides of the base scenario's section: ``cart: {depth_m: 2.0, floor: flat}``.

Everything is validated against the spec dataclasses: unknown keys (with a did-you-mean),
wrong types and out-of-range values raise :class:`ScenarioError`, whose one-line message
names the file that set the value, the key path, the value and what is allowed. The rules
that compare sections (the boot above the rim, the initial fill inside the cart, unique
sensor names, the number of fill steps, the pixels of a camera) and the files a scenario
names (an ``initial_fill`` heightmap, vehicle meshes) are checked when it is loaded.

``extends`` names a scenario preset, or a scenario file by a path that is relative to the
file that names it (it must end in ``.yaml`` or ``.yml``, or hold a ``/``).

A ``cameras`` list is the scenario's cameras, in its order. An entry whose ``name`` is a
camera of the base scenario overrides only the keys it gives of that camera (``{name: ipm,
width_px: 640, height_px: 360}`` keeps its mount, baseline and imaging); an entry with a
new name is a new camera and gives every key a camera needs. A base camera the list does
not name is left out.

A scenario file is UTF-8 YAML with unique mapping keys. Hostile files are refused by
limits, each a constant below: the bytes of a scenario and the files it extends
(:data:`MAX_SCENARIO_BYTES`), the values it expands to once YAML aliases are replaced by
their anchors' content (:data:`MAX_SCENARIO_NODES`), nesting depth
(:data:`MAX_NESTING_DEPTH`) and the length of the ``extends`` chain
(:data:`MAX_EXTENDS_CHAIN`).

The module is longer than the project's ~600 lines because reading the files (with their
limits), building the typed scenario and the rules across sections share the merge record
that lets every error name the file that set the value; the three are marked sections
(``# -- files``, ``# -- validation``, ``# -- rules across sections``).
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from scenes.calibration import CalibrationErrorSpec
from scenes.field import ArticulationSpec, TerrainSpec, VibrationSpec
from scenes.fill_model import CELL_RANGE_M, GrainFillModel, grid_size
from scenes.heightmap import Heightmap, load_heightmap_npz
from scenes.operation import ControllerSpec, PerceptionSpec
from scenes.plume import DustPlume, RisingDustSpec
from scenes.specs import (
    CartSpec,
    CombineSpec,
    FloorSpec,
    GrainSpec,
    SpecError,
    TractorSpec,
    bounds,
    check_mesh_file,
    file_problem,
)
from scenes.suggest import did_you_mean
from scenes.unload import AugerPath
from scenes.world import (
    MAX_IMAGE_PIXELS,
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

# -- limits --------------------------------------------------------------------------------

#: Most bytes a scenario file and every file it extends may hold together (chosen: a
#: preset is about 2 kB and an unload logged as waypoints at 5 Hz for ten minutes about
#: 60 kB; PyYAML's pure-Python parser reads some 100 kB a second, so a scenario at the
#: limit still validates in seconds).
MAX_SCENARIO_BYTES = 256 * 1024
#: Most values a scenario may expand to once YAML aliases are replaced by their anchors'
#: content (chosen: a scenario within MAX_SCENARIO_BYTES written out without aliases holds
#: at most about 130,000; anchors ten deep, each aliased ten times, expand to 10^10).
MAX_SCENARIO_NODES = 1_000_000
#: Deepest nesting of mappings and lists, the document itself being level 1 and aliases
#: expanded (chosen: the deepest value of a scenario, cameras[].imaging.noise.*, is at
#: level 6; PyYAML's composer recurses per level).
MAX_NESTING_DEPTH = 32
#: Most files in an ``extends`` chain, the scenario file included (chosen: the presets
#: chain at most three, quick → scenario_a → default).
MAX_EXTENDS_CHAIN = 16
#: Longest value shown in an error message, characters (chosen: a line a terminal shows
#: whole; longer values are cut and end with "...").
MAX_SHOWN_CHARS = 300
#: Shortest fill model time step, s (chosen: 50 times finer than the finest step of the
#: fill benchmark's knob sweep, 0.05 s, and 200 times finer than the 5 Hz control tick; a
#: finer step only costs time).
MIN_FILL_DT_S = 1e-3
#: Most fill model steps of a scenario, duration_s / fill.dt_s (chosen: the default
#: scenario takes 1,920; an unload's time series holds 48 bytes a step, 480 MB here).
MAX_FILL_STEPS = 10_000_000
#: Most cells of the fill model's grid, the cart's interior and its ground ring (chosen:
#: one float64 array of 4 M cells is 32 MB and the model keeps a few; the finest cell,
#: 5 mm, in the default 8.5 × 3.5 m cart needs 3.4 M, a 30 × 10 m cart at 5 mm 32 M).
MAX_FILL_CELLS = 4_000_000
#: Most auger vibration modes a scenario may list (chosen: a tube has a handful of modes
#: that matter; each one is evaluated every frame).
MAX_VIBRATION_MODES = 16
#: Highest a heightmap's initial fill may stand above the rim, m (chosen: the highest
#: heap the walls hold is half the narrower side times tan α above the rim, 0.74 m for
#: corn in a 3.5 m wide cart; heights in millimetres land far above).
HEAP_MARGIN_M = 1.5
#: Deepest a heightmap's initial fill may lie below the lowest floor point (cart frame
#: z = 0), m (chosen: float32 rounding and resampling leave a surface made on the floor
#: microns below it; rim-relative heights lie decimetres below).
FLOOR_TOLERANCE_M = 0.01
#: What an ``initial_fill`` heightmap file holds, for error messages.
_HEIGHTMAP_FORMAT = "expected an .npz with z (nx, ny) m, origin_xy_m (2,) and cell_xy_m (2,) m"
#: A list index in a key path (``cameras[0]``).
_LIST_INDEX = re.compile(r"\[\d+\]")


class ScenarioError(ValueError):
    """A scenario or preset file that does not validate; the message is one line (line
    breaks and other unprintable characters a file put into a key or a path are shown
    escaped)."""

    def __init__(self, message: str) -> None:
        super().__init__("".join(c if c.isprintable() else repr(c)[1:-1] for c in message))


@dataclass(frozen=True)
class InitialFill:
    """The grain in the cart at t = 0.

    ``empty``: none. ``level``: a flat surface at ``level_m`` above the lowest floor point
    (cart frame z), at most at the rim. ``heightmap``: a ``.npz`` file (path relative to
    the scenario file) with arrays ``z`` (nx, ny) m, ``origin_xy_m`` (2,) and
    ``cell_xy_m`` (2,) m (see :func:`scenes.heightmap.load_heightmap_npz`); NaN marks a
    cell without a value, which takes the floor. Its heights lie between the lowest floor
    point (less :data:`FLOOR_TOLERANCE_M`) and :data:`HEAP_MARGIN_M` above the rim, and
    at least one of them lies over the cart's interior.
    """

    kind: Literal["empty", "level", "heightmap"] = "empty"
    level_m: float = field(default=0.0, metadata=bounds(0.0, 10.0, unit="m"))
    path: str = ""


@dataclass(frozen=True)
class FillSettings:
    """Grain fill model knobs (the speed/accuracy trade of ``python -m benchmark fill``)."""

    cell_m: float = field(default=0.085, metadata=bounds(*CELL_RANGE_M, unit="m"))
    dt_s: float = field(default=0.2, metadata=bounds(MIN_FILL_DT_S, 10.0, unit="s"))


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
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    articulation: ArticulationSpec = field(default_factory=ArticulationSpec)
    vibration: VibrationSpec = field(default_factory=VibrationSpec)
    rising_dust: RisingDustSpec = field(default_factory=RisingDustSpec)
    calibration_error: CalibrationErrorSpec = field(default_factory=CalibrationErrorSpec)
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
        try:
            return _read_initial_heightmap(self)
        except ValueError as exc:
            raise ScenarioError(f"{self.source or '<scenario>'}: {exc}") from exc


def _read_initial_heightmap(s: Scenario) -> Heightmap:
    """The heightmap file of ``s``'s initial fill (its path is relative to the scenario
    file); ValueError (one line, from ``initial_fill.path`` on) when it is missing or not a
    heightmap file."""
    fill = s.initial_fill
    if not fill.path:
        raise ValueError(
            f"initial_fill.path = '': kind heightmap needs a file; {_HEIGHTMAP_FORMAT}"
        )
    path = Path(s.source).parent / fill.path if s.source else Path(fill.path)
    try:
        return load_heightmap_npz(path)
    except ValueError as exc:
        raise ValueError(
            f"initial_fill.path = {_shown(fill.path)}: {exc} (resolved to {_shown(str(path))}); "
            f"{_HEIGHTMAP_FORMAT}"
        ) from exc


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
    merged = _Merged()
    raw, source = _preset_section(section, name, section, "<preset>", merged)
    merged.sources[""] = source
    hints = typing.get_type_hints(Scenario)
    return _build(hints[section], raw, f"{section}.", merged)


def preset_summary(section: str | None, name: str) -> str:
    """The one-line ``summary`` of a preset file."""
    folder = PRESET_DIR if section is None else PRESET_DIR / section
    raw = _read_yaml(folder / f"{name}.yaml")
    return str(raw.get("summary", ""))


class _Refused(yaml.MarkedYAMLError):
    """A YAML document PyYAML would read but a scenario may not be."""


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing duplicate mapping keys (YAML requires unique keys;
    PyYAML would keep the last) and nesting deeper than :data:`MAX_NESTING_DEPTH` (its
    composer recurses once per level)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self._depth >= MAX_NESTING_DEPTH:
            raise _Refused(
                problem=f"nested deeper than {MAX_NESTING_DEPTH} levels",
                problem_mark=self.peek_event().start_mark,
            )
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            first_line: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if not isinstance(key, Hashable):
                    continue  # SafeConstructor reports the unhashable key below
                if key in first_line:
                    raise _Refused(
                        problem=f"duplicate key {_shown(key)} (first at line {first_line[key]})",
                        problem_mark=key_node.start_mark,
                    )
                first_line[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _read_yaml(path: Path, merged: _Merged | None = None) -> dict[str, Any]:
    """The top-level mapping of a YAML file. With ``merged``, the file counts toward the
    :data:`MAX_SCENARIO_BYTES` of the scenario being loaded."""
    used = merged.bytes_read if merged is not None else 0
    room = MAX_SCENARIO_BYTES - used
    try:
        with path.open("rb") as fh:
            content = fh.read(room + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read file ({exc.strerror})") from exc
    if len(content) > room:
        if merged is None or not merged.first_file:
            raise ScenarioError(
                f"{path}: larger than {MAX_SCENARIO_BYTES:,} bytes, the most a scenario "
                "file may hold"
            )
        raise ScenarioError(
            f"{merged.first_file}: the scenario and the files it extends hold more than "
            f"{MAX_SCENARIO_BYTES:,} bytes together, the most a scenario may hold "
            f"(reached reading {path})"
        )
    if merged is not None:
        merged.bytes_read += len(content)
        merged.first_file = merged.first_file or str(path)
    try:
        text = content.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{content[exc.start]:02x} at offset {exc.start}); "
            "a scenario file is YAML in UTF-8"
        ) from exc
    # Universal newlines, as a file opened in text mode reads them.
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    try:
        data = yaml.load(text, Loader=_ScenarioLoader)
    except _Refused as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{path}: refused{where}: {exc.problem}") from exc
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
    problem = file_problem(path)
    if path.suffix in (".yaml", ".yml") or problem != "no such file":
        if problem in ("no such file", "not a regular file"):
            raise ScenarioError(f"{path}: no such scenario file")
        if problem:
            raise ScenarioError(f"{path}: {problem}")
        return path
    name = str(path_or_name)
    candidate = PRESET_DIR / f"{name}.yaml"
    if not file_problem(candidate):
        return candidate
    names = preset_names()
    did = did_you_mean(name, names)
    raise ScenarioError(
        f"{name}: neither a scenario file nor a scenario preset (presets: {', '.join(names)}){did}"
    )


def _resolve_extends(name: str, referrer: Path) -> Path:
    """The file ``extends: name`` in ``referrer`` means: a path (ending in .yaml/.yml or
    holding a /) relative to ``referrer``'s folder, or else a scenario preset."""
    if name.endswith((".yaml", ".yml")) or "/" in name:
        candidate = referrer.parent / name
        problem = file_problem(candidate)
        if problem:
            what = "no such scenario file" if problem == "no such file" else problem
            raise ScenarioError(
                f"{referrer}: extends = {_shown(name)}: {what} (resolved to "
                f"{_shown(str(candidate))}; a path is relative to the folder of the file "
                "that names it)"
            )
        return candidate
    candidate = PRESET_DIR / f"{name}.yaml"
    if not file_problem(candidate):
        return candidate
    names = preset_names()
    did = did_you_mean(name, names)
    raise ScenarioError(
        f"{referrer}: extends = {_shown(name)}: not a scenario preset "
        f"(presets: {', '.join(names)}); "
        f"a scenario file is named by a path ending in .yaml{did}"
    )


class _Merged:
    """A merged raw mapping plus, for every key path, the file that set it; the rank of
    each file (0 for the scenario file, 1 for the file it extends, ...; a section preset
    takes the rank of the file naming it) and what the load has read so far (the first
    file, bytes and values copied, for the limits)."""

    def __init__(self) -> None:
        self.data: dict[str, Any] = {}
        self.sources: dict[str, str] = {}
        self.rank: dict[str, int] = {}
        self.bytes_read = 0
        self.nodes = 0
        self.first_file = ""

    def source_of(self, key_path: str) -> str:
        parts = _LIST_INDEX.sub("", key_path).split(".")
        while parts:
            found = self.sources.get(".".join(parts))
            if found:
                return found
            parts.pop()
        return self.sources.get("", "<scenario>")

    def nearest_source(self, key_paths: Iterable[str]) -> str:
        """Of the files that set ``key_paths``, the one nearest the scenario file (whose
        value came last)."""
        files = [self.source_of(k) for k in key_paths]
        return min(files, key=lambda f: self.rank.get(f, len(self.rank)))

    def set_rank(self, source: str, rank: int) -> None:
        self.rank[source] = min(self.rank.get(source, rank), rank)


def _overlay(
    target: dict[str, Any],
    patch: Mapping[str, Any],
    prefix: str,
    source: str,
    merged: _Merged,
    depth: int,
) -> None:
    """Deep-merge ``patch`` (whose values are at nesting level ``depth``) into ``target``,
    recording the source of every key set."""
    sources = merged.sources
    for key, value in patch.items():
        path = f"{prefix}{key}"
        old = target.get(key)
        if isinstance(value, Mapping) and isinstance(old, dict):
            _overlay(old, value, f"{path}.", source, merged, depth + 1)
        else:
            target[key] = _deep_copy(value, merged, source, path, depth)
            # Only a mapping being replaced has key paths of its own recorded below it.
            if isinstance(old, dict):
                for stale in [p for p in sources if p.startswith(f"{path}.")]:
                    del sources[stale]
        sources[path] = source


def _deep_copy(value: Any, merged: _Merged, source: str, key_path: str, depth: int) -> Any:
    """A copy of a YAML value at nesting level ``depth``, counted toward
    :data:`MAX_SCENARIO_NODES` (aliases are copied out, so they count every time)."""
    merged.nodes += 1
    if merged.nodes > MAX_SCENARIO_NODES:
        raise ScenarioError(
            f"{source}: {key_path}: the scenario expands to more than {MAX_SCENARIO_NODES:,} "
            "values (YAML aliases repeat their anchor's content each time)"
        )
    if depth > MAX_NESTING_DEPTH:
        raise ScenarioError(
            f"{source}: {key_path}: nested deeper than {MAX_NESTING_DEPTH} levels "
            "(with YAML aliases expanded)"
        )
    if isinstance(value, Mapping):
        return {k: _deep_copy(v, merged, source, key_path, depth + 1) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v, merged, source, key_path, depth + 1) for v in value]
    return value


def _preset_section(
    section: str, name: Any, where: str, source: str, merged: _Merged
) -> tuple[dict, str]:
    names = preset_names(section)
    if not isinstance(name, str) or name not in names:
        did = did_you_mean(name, names)
        raise ScenarioError(
            f"{source}: {where} = {_shown(name)}: unknown {section} preset "
            f"(allowed: {', '.join(names)}){did}"
        )
    path = PRESET_DIR / section / f"{name}.yaml"
    raw = _read_yaml(path, merged)
    for key in _META_KEYS:
        raw.pop(key, None)
    return raw, str(path)


def _merge_file(path: Path, merged: _Merged, chain: tuple[Path, ...]) -> None:
    if path.resolve() in chain:
        raise ScenarioError(f"{path}: extends: circular chain of scenario files")
    raw = _read_yaml(path, merged)
    source = str(path)
    rank = len(chain)
    merged.set_rank(source, rank)
    is_default = path.resolve() == (PRESET_DIR / "default.yaml").resolve()
    base = raw.pop("extends", None if is_default else "default")
    for key in _META_KEYS:
        raw.pop(key, None)
    if base is not None:
        if not isinstance(base, str):
            raise ScenarioError(
                f"{path}: extends = {_shown(base)}: must be a scenario name or path"
            )
        if len(chain) + 2 > MAX_EXTENDS_CHAIN:
            raise ScenarioError(
                f"{path}: extends = {_shown(base)}: the extends chain is longer than "
                f"{MAX_EXTENDS_CHAIN} files"
            )
        base_path = _resolve_extends(base, path)
        _merge_file(base_path, merged, (*chain, path.resolve()))
    if not merged.sources:
        merged.sources[""] = source
    for key, value in raw.items():
        if key in PRESET_SECTIONS and (
            isinstance(value, str) or (isinstance(value, Mapping) and "preset" in value)
        ):
            name = value if isinstance(value, str) else value["preset"]
            preset_raw, preset_source = _preset_section(key, name, key, source, merged)
            merged.set_rank(preset_source, rank)
            for stale in [p for p in merged.sources if p == key or p.startswith(f"{key}.")]:
                del merged.sources[stale]
            merged.data[key] = {}
            _overlay(merged.data[key], preset_raw, f"{key}.", preset_source, merged, 3)
            merged.sources[key] = preset_source
            if isinstance(value, Mapping):
                overrides = {k: v for k, v in value.items() if k != "preset"}
                _overlay(merged.data[key], overrides, f"{key}.", source, merged, 3)
        elif key in PRESET_SECTIONS and isinstance(value, Mapping) and "name" not in value:
            section = merged.data.get(key)
            if isinstance(section, dict) and "name" in section:
                section["name"] = f"{section['name']} (modified)"
            _overlay(merged.data, {key: value}, "", source, merged, 2)
        elif key == "cameras" and isinstance(value, list):
            _merge_cameras(value, source, merged)
        else:
            _overlay(merged.data, {key: value}, "", source, merged, 2)


def _merge_cameras(entries: list[Any], source: str, merged: _Merged) -> None:
    """Make ``entries`` (a file's ``cameras`` list) the merged cameras: an entry naming a
    camera of the list merged so far is deep-merged onto a copy of it, any other entry is
    taken as it is (see the module docstring)."""
    base = merged.data.get("cameras")
    by_name = {
        c["name"]: c
        for c in (base if isinstance(base, list) else [])
        if isinstance(c, dict) and isinstance(c.get("name"), Hashable)
    }
    cameras: list[Any] = []
    for i, entry in enumerate(entries):
        name = entry.get("name") if isinstance(entry, Mapping) else None
        old = by_name.get(name) if isinstance(name, Hashable) else None
        where = f"cameras[{i}]"
        if old is None:
            cameras.append(_deep_copy(entry, merged, source, where, 3))
        else:
            camera = _deep_copy(old, merged, source, where, 3)
            _overlay(camera, entry, f"{where}.", source, merged, 4)
            cameras.append(camera)
    for stale in [p for p in merged.sources if p == "cameras" or p.startswith("cameras[")]:
        del merged.sources[stale]
    merged.data["cameras"] = cameras
    merged.sources["cameras"] = source


def load_scenario(path_or_preset_name: str | Path) -> Scenario:
    """Read, compose and validate a scenario file or scenario preset.

    Raises :class:`ScenarioError` (one line: file, key path, value, what is allowed).
    """
    path = _resolve_path(path_or_preset_name)
    merged = _Merged()
    _merge_file(path, merged, ())
    scenario = _build(Scenario, merged.data, "", merged)
    scenario = dataclasses.replace(scenario, source=str(path))
    _check_scenario(scenario, merged)
    return scenario


# -- validation ----------------------------------------------------------------------------


def _shown(value: Any) -> str:
    """``repr(value)``, cut to :data:`MAX_SHOWN_CHARS`."""
    text = repr(value)
    return text if len(text) <= MAX_SHOWN_CHARS else f"{text[:MAX_SHOWN_CHARS]}..."


def _fail(merged: _Merged, key_path: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ScenarioError(f"{merged.source_of(key_path)}: {key_path} = {_shown(value)}: {allowed}")


def _fail_among(
    merged: _Merged, key_path: str, value: Any, allowed: str, related: Sequence[str]
) -> typing.NoReturn:
    """As :func:`_fail` for a rule comparing ``key_path`` with the ``related`` key paths:
    names the file that set the newest of them."""
    source = merged.nearest_source([key_path, *related])
    raise ScenarioError(f"{source}: {key_path} = {_shown(value)}: {allowed}")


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
    except SpecError as exc:
        related = [f"{prefix}{k}" for k in exc.related]
        _fail_among(merged, f"{prefix}{exc.key}", exc.value, exc.allowed, related)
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
        return _convert_number(tp, value, f, key_path, merged)
    if origin is tuple:
        return _convert_tuple(tp, value, f, key_path, merged)
    raise TypeError(f"unsupported field type {tp!r} at {key_path}")


def _convert_number(
    tp: type, value: Any, f: dataclasses.Field, key_path: str, merged: _Merged
) -> int | float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        hint = ""
        if isinstance(value, str) and _TEXT_EXPONENT.fullmatch(value):
            hint = f" (YAML reads {value} as text: write the mantissa with a dot, e.g. 1.0e-3)"
        _fail(merged, key_path, value, f"must be a number{_range_text(f)}{hint}")
    if tp is int:
        if isinstance(value, float) and not value.is_integer():
            _fail(merged, key_path, value, f"must be an integer{_range_text(f)}")
        number: int | float = int(value)
    else:
        # A YAML integer may be too large for a float (1e309 written out).
        if isinstance(value, int) and not abs(value) <= _FLOAT_MAX:
            _fail(merged, key_path, value, f"must be a finite number{_range_text(f)}")
        number = float(value)
        if not math.isfinite(number):
            _fail(merged, key_path, value, f"must be a finite number{_range_text(f)}")
    if not _in_bounds(f, number):
        kind = "an integer" if tp is int else "a finite number"
        _fail(merged, key_path, value, f"must be {kind}{_range_text(f)}")
    return number


_FLOAT_MAX = float(np.finfo(np.float64).max)
#: A number in exponent notation without a dot, which YAML 1.1 (PyYAML) reads as a string.
_TEXT_EXPONENT = re.compile(r"[-+]?[0-9]+[eE][-+]?[0-9]+")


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
    return f" in {'(' if lo_open else '['}{_bound_text(lo)}, {_bound_text(hi)}]{unit_text}"


def _bound_text(bound: float) -> str:
    """A bound as error messages show it: integers in full, other numbers by ``g``."""
    return str(bound) if isinstance(bound, int) else f"{bound:g}"


# -- rules across sections -----------------------------------------------------------------


def _check_scenario(s: Scenario, merged: _Merged) -> None:
    """The rules that compare sections of a loaded scenario, and the files it names."""
    _check_unique_names(s.cameras, "cameras", "camera", merged)
    _check_unique_names(s.lidars, "lidars", "LiDAR", merged)
    for i, cam in enumerate(s.cameras):
        pixels = cam.width_px * cam.height_px
        if pixels > MAX_IMAGE_PIXELS:
            raise ScenarioError(
                f"{merged.source_of('cameras')}: cameras[{i}] ({cam.name}): width_px × "
                f"height_px = {cam.width_px} × {cam.height_px} = {pixels:,} px: at most "
                f"{MAX_IMAGE_PIXELS:,} px a camera (3840 × 2160, 4K UHD)"
            )
    if len(s.vibration.modes) > MAX_VIBRATION_MODES:
        _fail(
            merged,
            "vibration.modes",
            f"{len(s.vibration.modes)} modes",
            f"a list of at most {MAX_VIBRATION_MODES} modes",
        )
    try:
        DustPlume.of(s)
    except ValueError as exc:
        raise ScenarioError(f"{merged.source_of('rising_dust')}: rising_dust: {exc}") from exc
    steps = s.duration_s / s.fill.dt_s
    if steps > MAX_FILL_STEPS:
        _fail_among(
            merged,
            "fill.dt_s",
            s.fill.dt_s,
            f"duration_s / dt_s = {s.duration_s:g} s / {s.fill.dt_s:g} s = {steps:,.0f} fill "
            f"steps: at most {MAX_FILL_STEPS:,} (raise fill.dt_s or shorten duration_s)",
            ["duration_s"],
        )
    nx, ny, ring = grid_size(s.cart.length_m, s.cart.width_m, s.fill.cell_m)
    cells = (nx + 2 * ring) * (ny + 2 * ring)
    if cells > MAX_FILL_CELLS:
        _fail_among(
            merged,
            "fill.cell_m",
            s.fill.cell_m,
            f"a {s.cart.length_m:g} × {s.cart.width_m:g} m cart at this cell size needs "
            f"{cells:,} fill-model cells (with the ground ring): at most {MAX_FILL_CELLS:,} "
            f"(raise fill.cell_m)",
            ["cart.length_m", "cart.width_m"],
        )
    rim = s.cart.rim_z_m
    boot = s.combine.boot_height_m
    if boot <= rim:
        _fail_among(
            merged,
            "combine.boot_height_m",
            boot,
            f"the auger boot must be above the cart's rim (cart.depth_m = {rim:g} m): the "
            "auger reaches over the wall",
            ["cart.depth_m"],
        )
    fill = s.initial_fill
    if fill.kind == "level":
        if fill.level_m > rim:
            _fail_among(
                merged,
                "initial_fill.level_m",
                fill.level_m,
                f"above the cart's rim (cart.depth_m = {rim:g} m); a level fill is at most the rim",
                ["cart.depth_m"],
            )
    elif fill.kind == "heightmap":
        top_m = _check_initial_heightmap(s, merged)
        if boot <= top_m:
            _fail_among(
                merged,
                "combine.boot_height_m",
                boot,
                f"the auger boot is inside the initial fill, whose top is at {top_m:g} m "
                "(cart frame)",
                ["initial_fill.path"],
            )
    for vehicle in ("cart", "combine", "tractor"):
        mesh = getattr(s, vehicle).mesh
        if mesh.path:
            path = Path(mesh.path)
            if not path.is_absolute() and s.source:
                path = Path(s.source).parent / path
            try:
                check_mesh_file(path)
            except ValueError as exc:
                key = f"{vehicle}.mesh.path"
                raise ScenarioError(
                    f"{merged.source_of(key)}: {key} = {_shown(mesh.path)}: {exc} (resolved to "
                    f"{_shown(str(path))})"
                ) from exc


def _check_unique_names(
    sensors: Sequence[CameraSpec | LidarMountSpec], section: str, what: str, merged: _Merged
) -> None:
    first: dict[str, int] = {}
    for i, sensor in enumerate(sensors):
        j = first.setdefault(sensor.name, i)
        if j != i:
            _fail(
                merged,
                f"{section}[{i}].name",
                sensor.name,
                f"{section}[{j}] has this name already ({what} names must be unique)",
            )


def _check_initial_heightmap(s: Scenario, merged: _Merged) -> float:
    """Check the heightmap file of ``s``'s initial fill against the cart; returns its
    highest value, m (cart frame)."""
    key = "initial_fill.path"
    try:
        hm = _read_initial_heightmap(s)
    except ValueError as exc:
        raise ScenarioError(f"{merged.source_of(key)}: {exc}") from exc
    z = hm.z[hm.valid].astype(np.float64)
    rim = s.cart.rim_z_m
    top_m, low_m = float(z.max()), float(z.min())
    if top_m > rim + HEAP_MARGIN_M:
        _fail_among(
            merged,
            key,
            s.initial_fill.path,
            f"heights up to {top_m:g} m; at most {rim + HEAP_MARGIN_M:g} m, the rim "
            f"(cart.depth_m = {rim:g} m) plus {HEAP_MARGIN_M:g} m of heap (heights are "
            "metres in the cart frame)",
            ["cart.depth_m"],
        )
    if low_m < -FLOOR_TOLERANCE_M:
        _fail(
            merged,
            key,
            s.initial_fill.path,
            f"heights down to {low_m:g} m; the cart frame's z = 0 is the lowest floor point "
            f"(at most {FLOOR_TOLERANCE_M:g} m below it)",
        )
    x, y = hm.cell_centres()
    half_l, half_w = 0.5 * s.cart.length_m, 0.5 * s.cart.width_m
    over_x = (x + 0.5 * hm.cell_xy_m[0] > -half_l) & (x - 0.5 * hm.cell_xy_m[0] < half_l)
    over_y = (y + 0.5 * hm.cell_xy_m[1] > -half_w) & (y - 0.5 * hm.cell_xy_m[1] < half_w)
    if not np.any(hm.valid & over_x[:, None] & over_y[None, :]):
        _fail_among(
            merged,
            key,
            s.initial_fill.path,
            f"no cell with a height lies over the cart's {s.cart.length_m:g} m × "
            f"{s.cart.width_m:g} m interior (centred on the cart frame's origin; origin_xy_m "
            "is the centre of cell (0, 0))",
            ["cart.length_m", "cart.width_m"],
        )
    return top_m
