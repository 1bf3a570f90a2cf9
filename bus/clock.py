"""Time, injected (trio's habit): shells read and wait on a :class:`Clock`, never on ``time``.

``SystemClock`` is the real one. ``ManualClock`` jumps: a wait that nothing ends returns at
once with the clock moved on by its timeout, so a test drives a node's timeouts (and the
real-time agent's sleeps) without sleeping. :class:`ClockKind` names the run's clocks.
"""

from __future__ import annotations

import threading
import time
from enum import StrEnum
from typing import Protocol


class ClockKind(StrEnum):
    """The run's clock (docs/design.md): the names the summary and the wire carry."""

    EXACT = "exact"  # in one process, the sequencer over every agent core
    VIRTUAL = "virtual"  # distributed, the coordinator grants every event
    REALTIME = "realtime"  # distributed, every agent on its wall clock


class Clock(Protocol):
    """What a shell needs of time."""

    def wall(self) -> float:
        """Seconds since the epoch (stamps in messages)."""

    def monotonic(self) -> float:
        """Seconds on a clock that never goes back (deadlines)."""

    def wait(self, event: threading.Event, timeout: float) -> bool:
        """Wait until ``event`` is set or ``timeout`` passed; True if it is set."""


class SystemClock:
    """The machine's clocks."""

    def wall(self) -> float:
        return time.time()

    def monotonic(self) -> float:
        return time.monotonic()

    def wait(self, event: threading.Event, timeout: float) -> bool:
        return event.wait(timeout)


class ManualClock:
    """A clock that moves only when waited on (autojump): for tests."""

    def __init__(self, start: float = 1_000.0) -> None:
        self.now = start

    def wall(self) -> float:
        return self.now

    def monotonic(self) -> float:
        return self.now

    def wait(self, event: threading.Event, timeout: float) -> bool:
        if not event.is_set():
            self.now += timeout
        return event.is_set()
