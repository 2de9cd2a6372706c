"""The machine yardstick: fixed workloads timed whenever a results section is written.

A benchmark's figures depend on the machine and on what else it was running. Every
section carries, measured in the same run just before it is written, the time of
workloads that never change: raw OpenCV ``StereoSGBM.compute`` (SGBM_3WAY and plain SGBM)
on a seeded random grey pair of :data:`SIZE_PX` with :data:`NUM_DISPARITIES` disparities
and block :data:`BLOCK_SIZE`, and a numpy float64 matrix product of
:data:`MATMUL_N` × :data:`MATMUL_N` and an FFT of :data:`FFT_N` points. Figures from two
machines (or two loads of one machine) compare after scaling by their yardsticks. Each
workload is the best of the runs; the workloads alternate within a round, so a change of
load falls on all of them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

#: The stereo workload: (width, height) px of the grey pair, its SGBM settings.
SIZE_PX = (1280, 720)
NUM_DISPARITIES = 128
BLOCK_SIZE = 5
#: The right image is the left one's scene shifted by this much, px (a matchable pair).
SHIFT_PX = 32
#: The numpy workloads.
MATMUL_N = 1024
FFT_N = 1 << 20
SEED = 0
#: Rounds of all workloads; the best of each counts. ``--quick`` runs one round.
REPEATS = 3
QUICK_REPEATS = 1


def _workloads() -> dict[str, Callable[[], Any]]:
    """Name -> workload, its inputs drawn from :data:`SEED`."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(SEED)
    width, height = SIZE_PX
    scene = rng.integers(0, 256, size=(height, width + SHIFT_PX), dtype=np.uint8)
    left = np.ascontiguousarray(scene[:, :width])
    right = np.ascontiguousarray(scene[:, SHIFT_PX:])
    a = rng.standard_normal((MATMUL_N, MATMUL_N))
    b = rng.standard_normal((MATMUL_N, MATMUL_N))
    signal = rng.standard_normal(FFT_N)

    def sgbm(mode: int) -> Callable[[], Any]:
        matcher = cv2.StereoSGBM.create(
            minDisparity=0,
            numDisparities=NUM_DISPARITIES,
            blockSize=BLOCK_SIZE,
            P1=8 * BLOCK_SIZE**2,
            P2=32 * BLOCK_SIZE**2,
            mode=mode,
        )
        return lambda: matcher.compute(left, right)

    return {
        "sgbm_3way_ms": sgbm(cv2.STEREO_SGBM_MODE_SGBM_3WAY),
        "sgbm_ms": sgbm(cv2.STEREO_SGBM_MODE_SGBM),
        "numpy_matmul_ms": lambda: a @ b,
        "numpy_fft_ms": lambda: np.fft.fft(signal),
    }


def measure(repeats: int = REPEATS) -> dict[str, Any]:
    """Best ms of each workload over ``repeats`` rounds (> 0), with the OpenCV version and
    thread count."""
    import cv2

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    workloads = _workloads()
    best = dict.fromkeys(workloads, float("inf"))
    for _ in range(repeats):
        for name, work in workloads.items():
            start = time.perf_counter()
            work()
            best[name] = min(best[name], 1000.0 * (time.perf_counter() - start))
    return {
        **best,
        "repeats": repeats,
        "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(),
    }


def describe(y: dict[str, Any]) -> str:
    """One sentence of the yardstick's figures for a results section."""
    width, height = SIZE_PX
    return (
        f"Yardstick (this run, fixed workloads to compare machines; best of {y['repeats']}): "
        f"raw `StereoSGBM.compute` on a seeded random {width}×{height} grey pair, "
        f"{NUM_DISPARITIES} disparities, block {BLOCK_SIZE}: SGBM_3WAY "
        f"{y['sgbm_3way_ms']:.1f} ms, SGBM {y['sgbm_ms']:.1f} ms (OpenCV {y['opencv']}, "
        f"{y['opencv_threads']} threads); numpy float64 {MATMUL_N}×{MATMUL_N} matmul "
        f"{y['numpy_matmul_ms']:.1f} ms, FFT of {FFT_N} points {y['numpy_fft_ms']:.1f} ms."
    )
