"""A progress bar for long commands: done / total, rate and time left, on one stderr line.

:class:`Progress` redraws the line in place (carriage return) at most every
``min_interval_s`` and always on the last item; :meth:`Progress.close` ends it with a
newline. A disabled bar (``--quiet``) writes nothing. The clock is injected, so the output
can be tested without sleeping.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from types import TracebackType
from typing import TextIO

#: Width of the bar, characters.
BAR_WIDTH = 24


def format_duration(seconds: float) -> str:
    """``H:MM:SS`` (``M:SS`` under an hour) of a non-negative duration, rounded up."""
    total = max(0, int(-(-seconds // 1)))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def format_line(done: int, total: int, rate_per_s: float | None, label: str) -> str:
    """The progress line: ``frames  3/10 [#######.................]  30%  1.50/s  ETA 0:05``.

    ``rate_per_s`` None (nothing done yet in this run) shows ``--/s  ETA --``.
    """
    width = len(str(total))
    share = done / total if total else 1.0
    filled = round(BAR_WIDTH * share)
    bar = "#" * filled + "." * (BAR_WIDTH - filled)
    if rate_per_s is None or rate_per_s <= 0.0:
        speed, eta = "--/s", "--"
    else:
        speed, eta = f"{rate_per_s:.2f}/s", format_duration((total - done) / rate_per_s)
    return f"{label} {done:>{width}}/{total} [{bar}] {100.0 * share:3.0f}%  {speed}  ETA {eta}"


class Progress:
    """Progress of ``total`` items, ``initial`` of them already done (a resumed run; the
    rate counts only the items done since the bar started).

    Parameters
    ----------
    stream:
        Where the line goes (default ``sys.stderr``).
    clock:
        Monotonic time in seconds (default ``time.monotonic``).
    enabled:
        False writes nothing.
    min_interval_s:
        Least time between redraws, s.
    """

    def __init__(
        self,
        total: int,
        *,
        label: str = "frames",
        initial: int = 0,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        enabled: bool = True,
        min_interval_s: float = 0.2,
    ) -> None:
        if total < 0 or not (0 <= initial <= total):
            raise ValueError(f"need 0 <= initial <= total, got initial={initial}, total={total}")
        self.total = total
        self.done = initial
        self.label = label
        self._initial = initial
        self._stream = stream
        self._clock = clock
        self._enabled = enabled
        self._min_interval_s = min_interval_s
        self._start = clock()
        self._last_draw: float | None = None
        self._width = 0
        self._line = ""
        self._closed = False
        self._draw(force=True)

    @property
    def rate_per_s(self) -> float | None:
        """Items per second since the bar started (None before the first item)."""
        elapsed = self._clock() - self._start
        new = self.done - self._initial
        return new / elapsed if new > 0 and elapsed > 0 else None

    def advance(self, n: int = 1) -> None:
        """``n`` more items done."""
        self.done = min(self.total, self.done + n)
        self._draw(force=self.done == self.total)

    def close(self) -> None:
        """Draw the final state and end the line."""
        if self._closed:
            return
        self._closed = True
        self._draw(force=True)
        if self._enabled:
            self._write("\n")

    def _write(self, text: str) -> None:
        stream = sys.stderr if self._stream is None else self._stream
        stream.write(text)
        stream.flush()

    def _draw(self, force: bool) -> None:
        if not self._enabled:
            return
        now = self._clock()
        recent = self._last_draw is not None and now - self._last_draw < self._min_interval_s
        if recent and not force:
            return
        self._last_draw = now
        line = format_line(self.done, self.total, self.rate_per_s, self.label)
        if line == self._line:
            return
        self._line = line
        pad = max(0, self._width - len(line))
        self._width = len(line)
        self._write("\r" + line + " " * pad)

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
