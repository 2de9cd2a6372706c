"""``python -m benchmark camera``: ms per stereo pair, render + image formation + lens.

The default scene at t = 100 s seen by the scenario's IPM stereo rig at 640×360 and
1280×720: rendering both views (colour), then forming both images with a clean lens
(Poisson and Gaussian shot noise), and with dust (10,000 small particles, the seed's
Fig. 3.30d) plus raindrops on the lens. Each figure is the mean over a few pairs after a
warm-up pair; the stages are timed separately and summed. Peers in the same run: the pair
rendered as two ``render`` calls against one ``render_views`` call (one shared shadow
map, the second view drawn while the first is rasterised), and the hybrid sensor (charge,
noise, ADC, tone curve) as numpy's separate steps against the compiled pass of
``form_image`` (which also meters the exposure).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

RESOLUTIONS = ((640, 360), (1280, 720))
QUICK_RESOLUTIONS = ((640, 360),)
PAIRS = 5
QUICK_PAIRS = 1
SCENE_TIME_S = 100.0
#: Lens state of the "dirty" rows: the seed's Fig. 3.30d (10,000 small dust particles)
#: plus 20 raindrops.
DUST_COUNT = 10_000
RAIN_COUNT = 20


def _mean_ms(fn: Any, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return 1000.0 * (time.perf_counter() - start) / repeats


def _row(world: Any, spec: Any, size: tuple[int, int], raster: Any, repeats: int) -> dict:
    """Figures of one resolution."""
    from render import build_scene
    from sensors.exposure import tone_map
    from sensors.imaging import form_image
    from sensors.lens_dust import LensDust
    from sensors.noise import digitize, expected_electrons, sample_electrons
    from sensors.rain import Raindrops
    from sensors.stereo import StereoCamera

    width, height = size
    sized = dataclasses.replace(spec, width_px=width, height_px=height)
    rig = StereoCamera.from_spec(sized, world)
    scene = build_scene(world, [rig.left, rig.right])
    cameras = {"left": rig.left, "right": rig.right}
    views: dict[str, np.ndarray] = {}

    def render_pair() -> None:
        for name, cam in cameras.items():
            views[name] = raster.render(world, cam, ("rgb",), scene=scene)["rgb"]

    def render_views() -> None:
        pair = raster.render_views(world, list(cameras.values()), [("rgb",)] * 2, scene=scene)
        for name, out in zip(cameras, pair, strict=True):
            views[name] = out["rgb"]

    def imaging_with(shot: str, dust: int = 0, rain: int = 0) -> Any:
        base = sized.imaging
        return dataclasses.replace(
            base,
            noise=dataclasses.replace(base.noise, shot_noise=shot),
            dust=dataclasses.replace(base.dust, count=dust),
            rain=dataclasses.replace(base.rain, count=rain),
        )

    rng = np.random.default_rng(0)
    poisson, gaussian = imaging_with("poisson"), imaging_with("fast")
    hybrid = imaging_with("hybrid")
    dirty = imaging_with("poisson", DUST_COUNT, RAIN_COUNT)
    dust = LensDust.sample(dirty.dust, (height, width), rng)
    rain = Raindrops.sample(dirty.rain, (height, width), rng)

    def form_pair(imaging: Any, **lens: Any) -> None:
        for name in cameras:
            form_image(views[name], imaging, rng, **lens)

    def numpy_pair(imaging: Any) -> None:
        """The hybrid sensor step by step in numpy (sensors.noise): the compiled pass's
        peer."""
        for name in cameras:
            noise = imaging.noise
            lam = expected_electrons(views[name], sized.imaging.exposure.exposure_s, noise)
            raw = digitize(sample_electrons(lam, noise, rng), noise)
            tone_map(raw, noise.bit_depth, imaging.exposure.tone)

    row: dict[str, Any] = {"resolution": f"{width}x{height}"}
    row["ms_render_pair_separately"] = _mean_ms(render_pair, repeats)
    row["ms_render_pair"] = _mean_ms(render_views, repeats)
    row["ms_sensor_pair_hybrid_numpy"] = _mean_ms(lambda: numpy_pair(hybrid), repeats)
    row["ms_imaging_pair_poisson"] = _mean_ms(lambda: form_pair(poisson), repeats)
    row["ms_imaging_pair_fast"] = _mean_ms(lambda: form_pair(gaussian), repeats)
    row["ms_imaging_pair_hybrid"] = _mean_ms(lambda: form_pair(hybrid), repeats)
    row["ms_imaging_pair_dust_rain"] = _mean_ms(
        lambda: form_pair(dirty, dust=dust, rain=rain), repeats
    )
    row["ms_pair_clean"] = row["ms_render_pair"] + row["ms_imaging_pair_poisson"]
    row["ms_pair_dust_rain"] = row["ms_render_pair"] + row["ms_imaging_pair_dust_rain"]
    return row


def run(quick: bool) -> dict[str, Any]:
    import scenes
    from render import Rasterizer

    scenario = scenes.load_scenario("default")
    world = scenario.world_at(SCENE_TIME_S)
    spec = scenario.camera("ipm")
    raster = Rasterizer()
    repeats = QUICK_PAIRS if quick else PAIRS
    sizes = QUICK_RESOLUTIONS if quick else RESOLUTIONS
    return {"resolutions": [_row(world, spec, size, raster, repeats) for size in sizes]}


def _fmt(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(bool(args.quick))
    columns = [
        ("resolution", "resolution"),
        ("ms_render_pair_separately", "render 2 views ms"),
        ("ms_render_pair", "render pair ms (render_views)"),
        ("ms_imaging_pair_poisson", "imaging pair ms (Poisson)"),
        ("ms_imaging_pair_fast", "imaging pair ms (Gaussian)"),
        ("ms_imaging_pair_hybrid", "imaging pair ms (hybrid)"),
        ("ms_sensor_pair_hybrid_numpy", "hybrid sensor pair ms, numpy steps"),
        ("ms_imaging_pair_dust_rain", "imaging pair ms (dust+rain)"),
        ("ms_pair_clean", "total clean ms"),
        ("ms_pair_dust_rain", "total dust+rain ms"),
    ]
    table = reporter.table(
        [c[1] for c in columns],
        [[_fmt(r[c[0]]) for c in columns] for r in figures["resolutions"]],
    )
    reporter.line(table)
    note = (
        f"Stereo pair of the IPM rig (130°, 0.20 m) on the default scene at t = "
        f"{SCENE_TIME_S:g} s; dust+rain: {DUST_COUNT} small dust particles and "
        f"{RAIN_COUNT} raindrops on the lens."
    )
    reporter.write_results(args, "camera", note, table)
    reporter.figures(figures)
    return 0
