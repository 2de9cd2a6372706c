"""``python -m grainsim ARGS`` in a child process under a memory limit and a timeout, for
the hostile-input tests of the commands: one definition of the limits and the child's
environment."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Address space a command may use (chosen: the imports of every command fit, with one
#: thread per numerical library; reading /dev/zero to the end or a declared 4 TB array
#: does not).
MEMORY_LIMIT_BYTES = 2 << 30
#: Seconds a command may take (chosen: the imports take about 2 s, six tiny frames 3 s).
TIMEOUT_S = 60.0


def limit_memory() -> None:
    """``preexec_fn`` of a child: cap its address space at :data:`MEMORY_LIMIT_BYTES`."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def child_env() -> dict[str, str]:
    """The child's environment: this checkout on the path, one thread per numerical
    library (OpenBLAS reserves memory per thread; cv2 alone would not fit the limit)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.update(dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1"))
    return env


def run(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``python -m grainsim ARGS`` in ``cwd`` under the memory limit and the timeout."""
    return subprocess.run(
        [sys.executable, "-m", "grainsim", *args],
        cwd=cwd,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        preexec_fn=limit_memory,
        check=False,
    )
