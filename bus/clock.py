"""Time, injected (trio's habit): shells read and wait on a :class:`Clock`, never on ``time``.

``SystemClock`` is the real one. ``ManualClock`` jumps: a wait that nothing ends returns at
once with the clock moved on by its timeout, so a test drives a node's timeouts (and the
real-time agent's sleeps) without sleeping. :class:`ClockKind` names the run's clocks.
"""

from __future__ import annotations

import _thread
import time
from enum import StrEnum
from typing import Protocol


class ClockKind(StrEnum):
    """The run's clock (docs/design.md): the names the summary and the wire carry."""

    EXACT = "exact"  # in one process, the sequencer over every agent core
    VIRTUAL = "virtual"  # distributed, the coordinator grants every event
    REALTIME = "realtime"  # distributed, every agent on its wall clock


class Waitable(Protocol):
    """What a clock waits on: a ``threading.Event``, or a :class:`Wake`."""

    def is_set(self) -> bool:
        """True once set (until cleared)."""

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until set or ``timeout`` passed; True if set."""


class Wake:
    """A ``threading.Event`` for one waiting thread, on one raw lock (held: not set).

    ``threading.Event`` waits and sets through ``threading.Condition`` in Python: a lock made
    for each wait, a deque of waiters, a dozen interpreted frames. The real-time driver waits
    once per firing, and those frames were 3 to 6% of its agents' CPU at 200 agents (issue 17).
    The same semantics for the calls the driver makes: ``set``, ``clear``, ``is_set``, ``wait``.
    """

    def __init__(self) -> None:
        self._lock = _thread.allocate_lock()
        self._lock.acquire()

    def set(self) -> None:
        try:  # noqa: SIM105  (no context manager made per call)
            self._lock.release()
        except RuntimeError:  # already set (released): setting twice is no change
            pass

    def clear(self) -> None:
        self._lock.acquire(False)

    def is_set(self) -> bool:
        return not self._lock.locked()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until set or ``timeout`` passed (None: no bound); True if set, and it stays set."""
        if self._lock.acquire(True, -1 if timeout is None else timeout):
            self._lock.release()
            return True
        return False


class Clock(Protocol):
    """What a shell needs of time."""

    def wall(self) -> float:
        """Seconds since the epoch (stamps in messages)."""

    def monotonic(self) -> float:
        """Seconds on a clock that never goes back (deadlines)."""

    def wait(self, event: Waitable, timeout: float) -> bool:
        """Wait until ``event`` is set or ``timeout`` passed; True if it is set."""


class SystemClock:
    """The machine's clocks."""

    def wall(self) -> float:
        return time.time()

    def monotonic(self) -> float:
        return time.monotonic()

    def wait(self, event: Waitable, timeout: float) -> bool:
        return event.wait(timeout)


class ManualClock:
    """A clock that moves only when waited on (autojump): for tests."""

    def __init__(self, start: float = 1_000.0) -> None:
        self.now = start

    def wall(self) -> float:
        return self.now

    def monotonic(self) -> float:
        return self.now

    def wait(self, event: Waitable, timeout: float) -> bool:
        # A wait lets the other threads run, as a real one does: compiled code calling compiled
        # code never hands the GIL over on its own, so a loop of waits would starve them.
        time.sleep(0)
        if not event.is_set():
            self.now += timeout
        return event.is_set()
