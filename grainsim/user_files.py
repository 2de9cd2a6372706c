"""Reading a file a user names without trusting what it is: only a regular file (after
symlinks are followed) is opened, and at most a stated number of bytes are read, so that a
FIFO, a device such as ``/dev/zero`` or a huge file becomes a one-line reason instead of a
hang or all the memory."""

from __future__ import annotations

import os
import stat
from pathlib import Path

#: One mebibyte, bytes.
MIB = 1 << 20


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _limit_text(max_bytes: int) -> str:
    if max_bytes % MIB == 0:
        return f"{max_bytes // MIB} MiB"
    return f"{max_bytes} bytes"


def check_regular_file(path: str | Path, max_bytes: int) -> int:
    """The size of ``path`` in bytes; ValueError naming why when it is not a regular file
    once symlinks are followed (a FIFO, a device, a directory, a socket) or is larger than
    ``max_bytes``. OSError when it cannot be looked at (missing, a symlink loop)."""
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"not a regular file ({_kind(info.st_mode)}); only regular files are read")
    if info.st_size > max_bytes:
        raise ValueError(
            f"{info.st_size} bytes, larger than the {_limit_text(max_bytes)} read at most"
        )
    return info.st_size


def read_regular_file(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path`` after :func:`check_regular_file`. The file is opened without
    blocking and checked again once open, so one swapped for a FIFO or a device between the
    check and the open is refused too, and one that grew past ``max_bytes`` meanwhile is
    refused without reading more than ``max_bytes + 1`` bytes."""
    check_regular_file(path, max_bytes)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    with os.fdopen(fd, "rb") as f:
        mode = os.fstat(f.fileno()).st_mode
        if not stat.S_ISREG(mode):
            raise ValueError(f"not a regular file ({_kind(mode)}); only regular files are read")
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"larger than the {_limit_text(max_bytes)} read at most")
    return data
