"""Domain randomisation of dataset frames: what a ``--randomize`` YAML file names, checked
strictly, and the per-frame draw.

A spec names only what varies; every section is optional::

    lighting:
      presets: [day, dusk_dust, overcast_rain, night]   # one drawn uniformly per frame
      sun_azimuth_deg: [0, 360]        # a [lo, hi] range is drawn uniformly; a number is fixed
      sun_elevation_deg: [5, 60]
    dust: {density_per_m3: [0, 3000]}  # airborne dust around the impact point
    lens_dirt: {count: [0, 5000], size_mm: [0.02, 0.2]}   # dust stuck on the lenses
    rain: {count: [0, 20]}             # raindrops on the lenses
    cart: [parker_1348, brandt_1020xr] # cart presets, one drawn uniformly
    combine: [s660, s790]              # combine presets
    initial_fill: {level_m: [0.0, 1.0]}   # a level initial fill at this height
    camera_mount:                      # uniform jitter ±value around each camera's mount
      along_tube: 0.05
      radial_deg: 3.0
      yaw_deg: 1.0
      pitch_deg: 1.0
      roll_deg: 1.0
      xyz_m: 0.02

A bad key or value raises :class:`grainsim.errors.InputError` with one line naming the
file, the key path, the value and what is allowed. :func:`draw` takes a
``numpy.random.Generator`` (one per frame: :func:`sensors.capture.frame_rng`) and makes
its draws in a fixed order, so a frame's randomisation depends only on the spec and that
stream.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from grainsim.errors import InputError, shown
from scenes import (
    CameraSpec,
    DustSpec,
    InitialFill,
    LensDustSpec,
    LightingSpec,
    MountSpec,
    RainSpec,
    Scenario,
    load_scenario,
    preset_names,
)
from scenes.specs import CartSpec, CombineSpec
from scenes.suggest import did_you_mean

#: A drawn range: (lo, hi) with lo <= hi (lo == hi is a fixed value).
Range = tuple[float, float]

#: Jitter keys of ``camera_mount`` and the MountSpec field each moves.
MOUNT_JITTER_KEYS = ("along_tube", "radial_deg", "yaw_deg", "pitch_deg", "roll_deg", "xyz_m")

#: Sections and their keys (None: the section itself is a list of preset names).
_SECTIONS: dict[str, tuple[str, ...] | None] = {
    "lighting": ("presets", "sun_azimuth_deg", "sun_elevation_deg"),
    "dust": ("density_per_m3",),
    "lens_dirt": ("count", "size_mm"),
    "rain": ("count",),
    "cart": None,
    "combine": None,
    "initial_fill": ("level_m",),
    "camera_mount": MOUNT_JITTER_KEYS,
}

#: Largest camera-mount jitter half-width per key (chosen: beyond these a "jitter" is a
#: different placement, which is what a placement study varies).
_JITTER_MAX = {
    "along_tube": 0.5,
    "radial_deg": 45.0,
    "yaw_deg": 30.0,
    "pitch_deg": 30.0,
    "roll_deg": 30.0,
    "xyz_m": 1.0,
}


@dataclass(frozen=True)
class RandomizeSpec:
    """A validated randomisation spec (module docstring); None / empty = not randomised.

    Ranges are (lo, hi) in the units of their key names; preset tuples hold preset names.
    ``text`` is the file's content (for the dataset card), ``source`` its path.
    """

    lighting_presets: tuple[str, ...] = ()
    sun_azimuth_deg: Range | None = None
    sun_elevation_deg: Range | None = None
    dust_density_per_m3: Range | None = None
    lens_dirt_count: Range | None = None
    lens_dirt_size_mm: Range | None = None
    rain_count: Range | None = None
    cart_presets: tuple[str, ...] = ()
    combine_presets: tuple[str, ...] = ()
    initial_fill_level_m: Range | None = None
    camera_mount_jitter: tuple[tuple[str, float], ...] = ()
    source: str = ""
    text: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types of everything drawn (not ``source``/``text``), for records."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in ("source", "text"):
                continue
            value = getattr(self, f.name)
            if f.name == "camera_mount_jitter":
                out[f.name] = {k: v for k, v in value}
            elif isinstance(value, tuple):
                out[f.name] = list(value)
            else:
                out[f.name] = value
        return out


@dataclass(frozen=True)
class PresetTable:
    """Spec objects of the presets a :class:`RandomizeSpec` may draw, resolved once in the
    main process (workers get them pickled)."""

    lighting: Mapping[str, LightingSpec] = field(default_factory=dict)
    cart: Mapping[str, CartSpec] = field(default_factory=dict)
    combine: Mapping[str, CombineSpec] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameDraw:
    """What one frame drew (the values used, whether randomised or the scenario's).

    ``mount_jitter``: per camera name, the offsets added to its mount (keys of
    :data:`MOUNT_JITTER_KEYS`; ``xyz_m`` is a (3,) offset, m). ``world_seed`` seeds the
    frame's stream and dust particles. ``time_fraction`` in [0, 1) places the frame
    within its slot of the unload.
    """

    time_fraction: float
    world_seed: int
    lighting_preset: str  # "" = the scenario's
    lighting: LightingSpec
    dust: DustSpec
    lens_dirt_count: int
    lens_dirt_size_mm: float
    rain_count: int
    cart_preset: str  # "" = the scenario's
    combine_preset: str  # "" = the scenario's
    initial_fill: InitialFill
    mount_jitter: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]


# -- reading and checking -------------------------------------------------------------------


def load_randomize(path: str | Path | None) -> RandomizeSpec:
    """Read and check a randomisation YAML file (None: nothing randomised).

    Raises :class:`InputError`: ``FILE: KEY = VALUE: what is allowed``, or ``path FILE:
    cannot read file (...)``.
    """
    if path is None:
        return RandomizeSpec()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError("path", f" {shown(path)}: cannot read file ({exc.strerror})") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError("", f"{shown(path)}: not valid YAML{where}: {problem}") from exc
    return parse_randomize(raw or {}, str(path), text)


def _fail(source: str, key: str, value: Any, allowed: str) -> InputError:
    return InputError("", f"{shown(source)}: {key} = {value!r}: {allowed}")


def _unknown(source: str, key: str, value: Any, allowed: tuple[str, ...]) -> InputError:
    did = did_you_mean(key.rsplit(".", 1)[-1], allowed)
    return _fail(source, key, value, f"unknown key (allowed: {', '.join(allowed)}){did}")


def _field_bounds(cls: type, name: str) -> tuple[float, float, bool, str]:
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    lo, hi, lo_open = f.metadata["bounds"]
    return lo, hi, lo_open, f.metadata.get("unit", "")


def _range(
    source: str,
    key: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    unit: str = "",
    integer: bool = False,
) -> Range:
    """A number (fixed) or a [lo, hi] list within [lo, hi] (left-open when ``lo_open``)."""
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]{' ' + unit if unit else ''}"
    kind = "integer" if integer else "number"
    allowed = f"must be a {kind} or a [lo, hi] list of {kind}s in {interval}, lo <= hi"
    items = list(value) if isinstance(value, list) else [value]
    if len(items) not in (1, 2) or (isinstance(value, list) and len(items) != 2):
        raise _fail(source, key, value, allowed)
    numbers = []
    for item in items:
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise _fail(source, key, value, allowed)
        if integer and not float(item).is_integer():
            raise _fail(source, key, value, allowed)
        if not ((item > lo if lo_open else item >= lo) and item <= hi):
            raise _fail(source, key, value, allowed)
        numbers.append(float(item))
    a, b = numbers[0], numbers[-1]
    if a > b:
        raise _fail(source, key, value, allowed)
    return (a, b)


def _presets(source: str, key: str, value: Any, section: str) -> tuple[str, ...]:
    names = preset_names(section)
    allowed = f"must be a non-empty list of {section} presets (allowed: {', '.join(names)})"
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _fail(source, key, value, allowed)
    for item in items:
        if not isinstance(item, str) or item not in names:
            raise _fail(source, key, value, f"{allowed}{did_you_mean(item, names)}")
    return tuple(items)


def parse_randomize(raw: Any, source: str = "<randomize>", text: str = "") -> RandomizeSpec:
    """Check a parsed randomisation mapping (see the module docstring)."""
    if not isinstance(raw, Mapping):
        raise _fail(source, "<top level>", raw, f"expected a mapping of {', '.join(_SECTIONS)}")
    values: dict[str, Any] = {"source": source, "text": text}
    for section, body in raw.items():
        if section not in _SECTIONS:
            raise _unknown(source, str(section), body, tuple(_SECTIONS))
        keys = _SECTIONS[section]
        if keys is None:
            values[f"{section}_presets"] = _presets(source, section, body, section)
            continue
        if not isinstance(body, Mapping) or not body:
            raise _fail(source, section, body, f"expected a mapping of {', '.join(keys)}")
        for key, value in body.items():
            where = f"{section}.{key}"
            if key not in keys:
                raise _unknown(source, where, value, keys)
            values.update(_section_value(source, section, str(key), where, value))
    jitter = {
        k: values.pop(f"{_JITTER_PREFIX}{k}")
        for k in MOUNT_JITTER_KEYS
        if f"{_JITTER_PREFIX}{k}" in values
    }
    values["camera_mount_jitter"] = tuple(jitter.items())
    return RandomizeSpec(**values)


def _section_value(source: str, section: str, key: str, where: str, value: Any) -> dict[str, Any]:
    if section == "lighting" and key == "presets":
        return {"lighting_presets": _presets(source, where, value, "lighting")}
    if section == "lighting":
        lo, hi, lo_open, unit = _field_bounds(LightingSpec, key)
        return {key: _range(source, where, value, lo, hi, lo_open=lo_open, unit=unit)}
    if section == "dust":
        lo, hi, lo_open, unit = _field_bounds(DustSpec, key)
        return {"dust_density_per_m3": _range(source, where, value, lo, hi, unit=unit)}
    if section in ("lens_dirt", "rain"):
        cls = LensDustSpec if section == "lens_dirt" else RainSpec
        lo, hi, lo_open, unit = _field_bounds(cls, key)
        r = _range(source, where, value, lo, hi, lo_open=lo_open, unit=unit, integer=key == "count")
        return {f"{section}_{key}": r}
    if section == "initial_fill":
        lo, hi, _, unit = _field_bounds(InitialFill, key)
        return {"initial_fill_level_m": _range(source, where, value, lo, hi, unit=unit)}
    # camera_mount: a half-width >= 0
    top = _JITTER_MAX[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not (0.0 <= value <= top):
        raise _fail(source, where, value, f"must be a jitter half-width in [0, {top:g}]")
    return {f"{_JITTER_PREFIX}{key}": float(value)}


_JITTER_PREFIX = "_jitter_"


# -- presets --------------------------------------------------------------------------------


def resolve_presets(spec: RandomizeSpec, scenario: Scenario) -> PresetTable:
    """The spec objects of every preset ``spec`` draws, composed the way a scenario file
    naming them would be (through :func:`scenes.load_scenario`)."""
    wanted = (
        [("lighting", name) for name in spec.lighting_presets]
        + [("cart", name) for name in spec.cart_presets]
        + [("combine", name) for name in spec.combine_presets]
    )
    table: dict[str, dict[str, Any]] = {"lighting": {}, "cart": {}, "combine": {}}
    if not wanted:
        return PresetTable()
    with tempfile.TemporaryDirectory(prefix="grainsim-presets-") as tmp:
        for section, name in wanted:
            path = Path(tmp) / f"{section}_{name}.yaml"
            path.write_text(f"extends: default\n{section}: {name}\n", encoding="utf-8")
            table[section][name] = getattr(load_scenario(path), section)
    return PresetTable(table["lighting"], table["cart"], table["combine"])


# -- drawing --------------------------------------------------------------------------------


def _uniform(rng: np.random.Generator, r: Range | None, default: float) -> float:
    """One uniform draw from ``r`` (always drawn, so the stream's use does not depend on
    which ranges are fixed); ``default`` when ``r`` is None."""
    u = float(rng.random())
    if r is None:
        return default
    return r[0] + u * (r[1] - r[0])


def _choice(rng: np.random.Generator, names: tuple[str, ...]) -> str:
    """One preset name drawn uniformly ("" when ``names`` is empty: keep the scenario's)."""
    k = int(rng.integers(0, 1 << 30))
    return names[k % len(names)] if names else ""


def draw(
    spec: RandomizeSpec,
    scenario: Scenario,
    presets: PresetTable,
    rng: np.random.Generator,
) -> FrameDraw:
    """One frame's randomisation from ``rng`` (a fixed sequence of draws)."""
    time_fraction = float(rng.random())
    world_seed = int(rng.integers(0, 2**31 - 1))
    lighting_name = _choice(rng, spec.lighting_presets)
    lighting = presets.lighting.get(lighting_name, scenario.lighting)
    lighting = dataclasses.replace(
        lighting,
        sun_azimuth_deg=_uniform(rng, spec.sun_azimuth_deg, lighting.sun_azimuth_deg),
        sun_elevation_deg=_uniform(rng, spec.sun_elevation_deg, lighting.sun_elevation_deg),
    )
    dust = dataclasses.replace(
        scenario.dust,
        density_per_m3=_uniform(rng, spec.dust_density_per_m3, scenario.dust.density_per_m3),
    )
    camera = scenario.cameras[0].imaging if scenario.cameras else None
    dirt_default = camera.dust.count if camera else 0
    dirt_size_default = camera.dust.size_mm if camera else LensDustSpec().size_mm
    rain_default = camera.rain.count if camera else 0
    lens_dirt_count = round(_uniform(rng, spec.lens_dirt_count, dirt_default))
    lens_dirt_size = _uniform(rng, spec.lens_dirt_size_mm, dirt_size_default)
    rain_count = round(_uniform(rng, spec.rain_count, rain_default))
    cart_name = _choice(rng, spec.cart_presets)
    combine_name = _choice(rng, spec.combine_presets)
    level = _uniform(rng, spec.initial_fill_level_m, 0.0)
    fill = (
        InitialFill(kind="level", level_m=level)
        if spec.initial_fill_level_m is not None
        else scenario.initial_fill
    )
    jitter_spec = dict(spec.camera_mount_jitter)
    jitters = []
    for cam in scenario.cameras:
        offsets: list[tuple[str, Any]] = []
        for key in MOUNT_JITTER_KEYS:
            n = 3 if key == "xyz_m" else 1
            u = rng.random(n) * 2.0 - 1.0
            half = jitter_spec.get(key, 0.0)
            if key in jitter_spec:
                value = tuple(float(v) for v in u * half) if n == 3 else float(u[0] * half)
                offsets.append((key, value))
        jitters.append((cam.name, tuple(offsets)))
    return FrameDraw(
        time_fraction=time_fraction,
        world_seed=world_seed,
        lighting_preset=lighting_name,
        lighting=lighting,
        dust=dust,
        lens_dirt_count=int(lens_dirt_count),
        lens_dirt_size_mm=float(lens_dirt_size),
        rain_count=int(rain_count),
        cart_preset=cart_name,
        combine_preset=combine_name,
        initial_fill=fill,
        mount_jitter=tuple(jitters),
    )


def _jittered_mount(mount: MountSpec, offsets: Mapping[str, Any]) -> MountSpec:
    changes: dict[str, Any] = {}
    for key, delta in offsets.items():
        if key == "xyz_m":
            changes[key] = tuple(float(a + b) for a, b in zip(mount.xyz_m, delta, strict=True))
            continue
        lo, hi, _, _ = _field_bounds(MountSpec, key)
        changes[key] = float(np.clip(getattr(mount, key) + delta, lo, hi))
    return dataclasses.replace(mount, **changes)


def apply(
    spec: RandomizeSpec, scenario: Scenario, presets: PresetTable, frame: FrameDraw
) -> Scenario:
    """``scenario`` with ``frame``'s draw applied (lighting, dust, vehicles, initial fill,
    every camera's lens and mount)."""
    jitter = dict(frame.mount_jitter)
    cameras: list[CameraSpec] = []
    for cam in scenario.cameras:
        imaging = cam.imaging
        if spec.lens_dirt_count is not None or spec.lens_dirt_size_mm is not None:
            imaging = dataclasses.replace(
                imaging,
                dust=dataclasses.replace(
                    imaging.dust, count=frame.lens_dirt_count, size_mm=frame.lens_dirt_size_mm
                ),
            )
        if spec.rain_count is not None:
            imaging = dataclasses.replace(
                imaging, rain=dataclasses.replace(imaging.rain, count=frame.rain_count)
            )
        mount = _jittered_mount(cam.mount, dict(jitter.get(cam.name, ())))
        cameras.append(dataclasses.replace(cam, imaging=imaging, mount=mount))
    return dataclasses.replace(
        scenario,
        lighting=frame.lighting,
        dust=frame.dust,
        cart=presets.cart.get(frame.cart_preset, scenario.cart),
        combine=presets.combine.get(frame.combine_preset, scenario.combine),
        initial_fill=frame.initial_fill,
        cameras=tuple(cameras),
    )
