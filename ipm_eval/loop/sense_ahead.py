"""Sensing ahead: tick k + 1's sensors in a worker thread while tick k is perceived and
controlled.

Rendered sensors take most of a tick. The guess is that the command stays — the auger as
it was and no nudge (about 97 % of the presets' ticks) — so the worker advances a copy of
the plant one period under that command and senses it. When the command does stay the
guess is tick k + 1 exactly as sensing it after the control would be; when it does not,
the guess is dropped, the lens state the guess changed (raindrops carried from frame to
frame) is put back as it was when the guess began, and the caller senses tick k + 1
again from the true plant. Either way the run is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Generic, Protocol, TypeVar

TickT = TypeVar("TickT")


class CopyablePlant(Protocol):
    """A plant the guess can advance without touching the true one."""

    def copy(self) -> Any:
        """An independent copy."""
        ...


class LensKeeper(Protocol):
    """What carries lens state from frame to frame (a
    :class:`sensors.capture.StereoCapturer`)."""

    def lens_state(self) -> Any:
        """The state, to restore later."""
        ...

    def restore_lens_state(self, state: Any) -> None:
        """Put back a state :meth:`lens_state` returned."""
        ...


class SenseAhead(Generic[TickT]):
    """One worker thread guessing the next tick.

    Parameters
    ----------
    sense_next:
        ``sense_next(k, plant, auger_on)``: tick ``k`` from ``plant`` (the previous tick's,
        a copy here) advanced one period in place with the auger ``auger_on``, sensed.
    lens:
        What keeps lens state between frames, or None.

    Attributes
    ----------
    kept:
        Guesses taken so far.
    """

    def __init__(
        self,
        sense_next: Callable[[int, Any, bool], TickT],
        lens: LensKeeper | None = None,
    ) -> None:
        self._sense_next = sense_next
        self._lens = lens
        self._workers = ThreadPoolExecutor(1)
        self._guess: tuple[Future[TickT], bool, Any] | None = None
        self.kept = 0

    def submit(self, k: int, plant: CopyablePlant, auger_on: bool) -> None:
        """Start sensing tick ``k`` from a copy of ``plant`` (taken now: the command may
        still change the true plant) with the auger ``auger_on`` and no nudge."""
        if self._guess is not None:
            raise RuntimeError("SenseAhead.submit: the last guess was not taken yet")
        lens = None if self._lens is None else self._lens.lens_state()
        job = self._workers.submit(self._sense_next, k, plant.copy(), auger_on)
        self._guess = (job, auger_on, lens)

    @property
    def pending(self) -> bool:
        """Whether a guess was submitted and not taken."""
        return self._guess is not None

    def take(self, auger_on: bool, nudged: bool) -> TickT | None:
        """The guessed tick when the command stayed (the auger ``auger_on`` as guessed and
        not ``nudged``); else None, with the lens state as it was when the guess began.
        Waits for the worker either way; an error it raised is raised here."""
        if self._guess is None:
            raise RuntimeError("SenseAhead.take: no guess was submitted")
        job, guessed_auger, lens = self._guess
        self._guess = None
        sensed = job.result()
        if auger_on == guessed_auger and not nudged:
            self.kept += 1
            return sensed
        if self._lens is not None:
            self._lens.restore_lens_state(lens)
        return None

    def close(self) -> None:
        """Wait for the worker and stop it."""
        self._guess = None
        self._workers.shutdown(wait=True)
