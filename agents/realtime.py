"""The agent's real-time driver: wake at the next trigger instant or message, on wall time.

Rules (DESIGN section 4, real time; section 7, faults):

1. Sim time is ``speed (wall - t0)``, ``t0`` from the start message, read on a monotonic
   clock anchored at the start (a wall clock step cannot move it back); before t0 it is 0.
2. At the start, broadcast x(0) (seq 1, t = 0); begin once every neighbour's initial broadcast
   is in. A neighbour's copy is taken on arrival, at the receiver's own sim time (what a
   robot does): through the fault layer, so a delayed copy is held until ``stamp + delay``
   (or applied at once if it arrived later than that). Its delivery delay (sim time applied
   minus the sender's stamp) is recorded.
3. One thread waits (never spins) until the earliest of: the next trigger instant, the next
   held delivery, its crash time, the horizon; a message wakes it early. A trigger already
   due when it looks (it woke late) fires at once, at the sim time it fires: the lateness
   (wall fired minus wall planned) is recorded per broadcast. If it was so late that psi fell
   to zero or below, psi restarts at psi0 (core rule 9): else F(0) >= 0 after the broadcast
   and it would broadcast again at once, as fast as it can (seen: 26,000 broadcasts after a
   0.5 s pause).
4. At its crash time the agent reports and waits for the coordinator's ``kill`` (bounded);
   then it dies. At the horizon it finishes and reports by itself: a run started completes
   without the coordinator.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable

from agents.core import AgentReport
from agents.driver import Driver, Reject
from agents.runtime import AgentRuntime
from bus.clock import Clock
from bus.keys import RunKeys
from bus.messages import GrantMsg, StateMsg
from bus.transport import Bus
from coordinator.sequencer import DELIVER

KILL_WAIT_S = 5.0  # how long a crashed agent waits for the coordinator to hold its report


def lower_timer_slack() -> None:
    """Ask the kernel to wake this process within 1 ns of its timers (default 50 us slack):
    measured here, it halves the median wake-up lateness."""
    import ctypes  # only the real-time clock needs it: the virtual clock's agents stay lean

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK


class RealtimeAgent(Driver):
    """Drives one agent's runtime on wall time (rules at the top of this module).

    ``lock`` is the node's: the message handlers and this driver's thread take turns under it.
    """

    def __init__(
        self, bus: Bus, keys: RunKeys, runtime: AgentRuntime, clock: Clock, reject: Reject,
        lock: threading.Lock, crash_at: float | None, on_report: Callable[[AgentReport], None],
        on_kill: Callable[[], None],
    ) -> None:  # fmt: skip
        super().__init__(bus, keys, runtime, clock, reject)
        self.lock = lock
        self.crash_at = crash_at
        self.on_report = on_report
        self.on_kill = on_kill
        self.lateness: list[float] = []
        self.delivery_delay: list[float] = []
        self.applied: list[tuple[str, int, float]] = []  # (sender, seq, sim time applied), for replay
        self._wake = threading.Event()
        self._killed = threading.Event()
        self._done = False
        self._t0 = math.inf
        self._speed = 1.0
        self._mono0 = 0.0
        self._crash_report: AgentReport | None = None

    # -- time ----------------------------------------------------------------------------
    def _wall_now(self) -> float:
        """The wall clock as it was at the start, moved on by the monotonic clock."""
        return self._wall_at_start + (time.monotonic() - self._mono0)

    def sim_now(self) -> float:
        """Rule 1."""
        return max(0.0, self._speed * (self._wall_now() - self._t0))

    def _wall_of(self, t: float) -> float:
        """The monotonic instant of sim time ``t``."""
        return self._mono0 + (self._t0 + t / self._speed - self._wall_at_start)

    # -- inputs (under the lock) ---------------------------------------------------------
    def start(self, x0: list[float], t0: float, speed: float) -> None:
        """Rule 2: broadcast x(0) and start the driver thread."""
        self._t0, self._speed = t0, speed
        self._mono0, self._wall_at_start = time.monotonic(), self.clock.wall()
        self.publish_state(self.core.start(x0))
        threading.Thread(target=self._drive, name="realtime-driver", daemon=True).start()

    def on_state(self, sender: str, msg: StateMsg) -> None:
        """Rule 2."""
        core = self.core
        if self._done or self.runtime.crashed is not None:
            return
        now = max(self.sim_now(), core.t_ref)
        if now >= core.config.t_end or (self.crash_at is not None and now >= self.crash_at):
            self._wake.set()  # past the horizon or the crash: nothing more is received
            return
        if not self.accept(sender, msg, not_before=0.0):
            return
        outcome, t_apply = self.runtime.on_copy(now, sender, msg.seq, msg.t, tuple(msg.x_hat))
        if outcome == "applied":
            if msg.seq > 1:  # the initial broadcasts are set-up, before t0
                self.delivery_delay.append(now - msg.t)
            self.applied.append((sender, msg.seq, now))
            if not core.running and core.ready:
                core.begin()
        elif outcome == "dropped":
            self.publish_fault("drop", sender, msg.seq, msg.t)
        elif outcome == "delayed":
            self.publish_fault("delay", sender, msg.seq, msg.t, t_apply)
        else:
            self.reject(f"state from {sender}: seq {msg.seq} not above the last applied")
        self._wake.set()

    def on_grant(self, grant: GrantMsg) -> None:
        """The coordinator holds the crash report: die (rule 4)."""
        if grant.kind == "kill" and self._crash_report is not None:
            self._killed.set()

    # -- the driver thread ---------------------------------------------------------------
    def _drive(self) -> None:
        lower_timer_slack()
        while True:
            with self.lock:
                if self._done:
                    return
                wake_at = self._step()
            if wake_at is None:
                break
            self._wake.wait(max(0.0, wake_at - time.monotonic()))
            self._wake.clear()
        if self._crash_report is not None:
            self._killed.wait(KILL_WAIT_S)
            self.on_kill()

    def _step(self) -> float | None:
        """Do what is due (rule 3, 4); the monotonic instant to wake at, or None when done."""
        core = self.core
        t_end = core.config.t_end
        while True:
            now = self.sim_now()
            if self.crash_at is not None and now >= self.crash_at:
                self._crash(max(self.crash_at, core.t_ref))
                return None
            if now >= t_end:
                self._done = True
                self.on_report(core.finish(max(t_end, core.t_ref)))
                return None
            plan = self.runtime.plan() if core.running else None
            due = [t_end] + ([] if self.crash_at is None else [self.crash_at])
            if plan is None or plan[0] > now:
                nxt = min([*due, *([] if plan is None else [plan[0]])])
                return self._wall_of(nxt)
            t = max(now, core.t_ref)
            if plan[1] == DELIVER:
                copy, outcome = self.runtime.deliver(t)  # now: it may have arrived after stamp + delay
                if outcome == "stale":
                    self.publish_fault("stale", copy.sender, copy.seq, copy.t, copy.t_apply)
                elif outcome == "applied":
                    self.delivery_delay.append(t - copy.t)
                    self.applied.append((copy.sender, copy.seq, t))
                continue
            b = self.runtime.fire(t)
            self.lateness.append((t - plan[0]) / self._speed)  # wall fired - wall planned
            self.publish_state(b)
            if core.psi <= 0.0:  # it fired late enough for psi to fall: core rule 9
                core.restart_psi()

    def _crash(self, t: float) -> None:
        self._done = True
        self._crash_report = self.runtime.crash(t)
        self.publish_fault("crash", None, 0, t)
        self.on_report(self._crash_report)
