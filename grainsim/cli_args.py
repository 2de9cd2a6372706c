"""Checks of the arguments several commands share; each raises :class:`UsageError` with
one line naming the option, the value and what is allowed. :func:`options` turns a library
function's :class:`InputError` into the command's :class:`UsageError`."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from grainsim.errors import InputError, UsageError, shown


@contextlib.contextmanager
def options(**names: str) -> Iterator[None]:
    """Within the block, an :class:`InputError` of a library call is raised again as a
    :class:`UsageError` that calls each parameter by the option that sets it (``names``:
    parameter → option, e.g. ``t_s="--time"``; :meth:`InputError.worded`)."""
    try:
        yield
    except InputError as exc:
        raise UsageError(exc.worded(names)) from exc


def resolution(text: str | None) -> tuple[int, int] | None:
    """``WIDTHxHEIGHT`` → (width, height) px within :data:`scenes.world.IMAGE_SIZE_RULE`;
    None stays None."""
    from scenes.world import IMAGE_SIZE_RULE, image_size_allowed

    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not image_size_allowed(w, h):
        raise UsageError(f"--resolution {shown(text)}: {IMAGE_SIZE_RULE}")
    return w, h


def _writable_place(option: str, path: Path, what: str) -> None:
    """Refuse ``path`` (a directory or file still to be made) when the nearest of its
    ancestors that exists is not a directory, or is one this process may not write into
    (permission bits, a read-only file system)."""
    for parent in path.parents:
        if not parent.exists():
            continue
        if not parent.is_dir():
            raise UsageError(
                f"{option} {shown(path)}: cannot {what} there: {shown(parent)} is not a directory"
            )
        if not os.access(parent, os.W_OK | os.X_OK):
            raise UsageError(
                f"{option} {shown(path)}: cannot {what} there: {shown(parent)} is not writable"
            )
        return


def output_dir(path: str | Path, option: str = "--out") -> Path:
    """``--out``: a directory that may exist (not a file) and can be written, checked
    before any work: an existing one must allow writing, a missing one must be creatable
    (the nearest existing ancestor a writable directory). Nothing is created."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{option} {shown(out)}: exists and is not a directory")
    if out.is_dir():
        if not os.access(out, os.W_OK | os.X_OK):
            raise UsageError(f"{option} {shown(out)}: directory is not writable")
    else:
        _writable_place(option, out, "make a directory")
    return out


def output_file(path: str | Path, option: str = "--out") -> Path:
    """An output file: not a directory, not under a file, and writable (an existing file
    must be a regular one that allows writing), checked before any work. Nothing is
    created."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{option} {shown(out)}: cannot write a file there: it is a directory")
    if out.exists():
        if not out.is_file():
            raise UsageError(
                f"{option} {shown(out)}: cannot write a file there: it exists and is not a "
                "regular file"
            )
        if not os.access(out, os.W_OK):
            raise UsageError(f"{option} {shown(out)}: cannot write a file there: not writable")
        return out
    _writable_place(option, out, "write a file")
    return out


def rerun_file(path: str | Path | None) -> Path | None:
    """``--rerun``: a ``.rrd`` file name that can be written (:func:`output_file`), or
    None."""
    if path is None:
        return None
    if not str(path).endswith(".rrd"):
        raise UsageError(f"--rerun {shown(path)}: expected a .rrd file name")
    return output_file(path, "--rerun")


def mcap_file(path: str | Path | None) -> Path | None:
    """``--mcap``: an ``.mcap`` file name that can be written (:func:`output_file`), or
    None."""
    if path is None:
        return None
    if not str(path).endswith(".mcap"):
        raise UsageError(f"--mcap {shown(path)}: expected a .mcap file name")
    return output_file(path, "--mcap")


def add_executor_arguments(parser: Any) -> None:
    """``--workers K`` and ``--ray auto|ADDRESS`` (see :func:`executor_choice`)."""
    parser.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default 1)"
    )
    parser.add_argument(
        "--ray",
        metavar="auto|ADDRESS",
        help="run frames as Ray tasks (needs pip install 'grainsim[ray]')",
    )


def executor_choice(workers: int | None, ray: str | None) -> int:
    """The number of local workers (1 by default); ``--workers`` and ``--ray`` exclude each
    other."""
    if ray is not None and workers is not None:
        raise UsageError("--workers and --ray exclude each other (Ray schedules its own workers)")
    n = 1 if workers is None else workers
    if n < 1:
        raise UsageError(f"--workers {n}: must be an integer >= 1")
    return n
