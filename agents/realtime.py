"""The agent's real-time driver: wake at the next trigger instant or message, on wall time.

Rules (docs/design.md, real time; section 7, faults):

1. Sim time is ``speed (wall - t0)``, ``t0`` from the start message, read on a monotonic
   clock anchored at the start (a wall clock step cannot move it back); before t0 it is 0.
2. At the start, broadcast x(0) (seq 1, t = 0); begin once every neighbour's initial broadcast
   is in. A neighbour's copy is taken on arrival, at the receiver's own sim time (what a
   robot does): through the fault layer, so a delayed copy is held until ``stamp + delay``
   (or applied at once if it arrived later than that). Its delivery delay (sim time applied
   minus the sender's stamp) is recorded.
3. One thread waits (never spins) until the earliest of: the next trigger instant, the next
   held delivery, its crash time, the horizon; a message that moves the plan before that instant
   wakes it early (a later plan it finds when it wakes). A trigger already
   due when it looks (it woke late) fires at once, at the sim time it fires: the lateness
   (wall fired minus wall planned) is recorded per broadcast. If it was so late that psi fell
   to zero or below, psi restarts at psi0 (core rule 9): else F(0) >= 0 after the broadcast
   and it would broadcast again at once, as fast as it can (seen: 26,000 broadcasts after a
   0.5 s pause).
4. At its crash time the agent reports and waits for the coordinator's ``kill`` (bounded);
   then it dies. At the horizon it finishes and reports by itself (``control`` stop changes
   nothing): a run started completes without the coordinator.
5. Every reading of time and every wait is the injected clock's (:mod:`etswarm.bus.clock`).
"""

from __future__ import annotations

import contextlib
import math
import threading

from etswarm.agents.driver import AgentSetupError, Driver, DriverContext, Timing
from etswarm.agents.runtime import CopyOutcome
from etswarm.bus.clock import ClockKind, Wake
from etswarm.bus.plan import EventKind
from etswarm.bus.wire import Control, Grant, State

KILL_WAIT_S = 5.0  # how long a crashed agent waits for the coordinator to hold its report


def lower_timer_slack() -> None:
    """Ask the kernel to wake this process within 1 ns of its timers (default 50 us slack):
    measured here, it halves the median wake-up lateness."""
    import ctypes  # only the real-time clock needs it: the virtual clock's agents stay lean

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK


class RealtimeAgent(Driver):
    """Drives one agent's runtime on wall time (rules at the top of this module).

    ``ctx.lock`` is the node's: the message handlers and this driver's thread take turns under it.
    """

    kind = ClockKind.REALTIME

    def __init__(self, ctx: DriverContext) -> None:
        super().__init__(ctx)
        self.lock = ctx.lock
        self.crash_at = ctx.crash_at
        self.lateness: list[float] = []
        self.delivery_delay: list[float] = []
        self.applied: list[tuple[str, int, float]] = []  # (sender, seq, sim time applied), for replay
        self._wake = Wake()  # set by a handler, waited on by the driver thread alone
        self._wake_at = math.inf  # the monotonic instant the driver thread sleeps until
        self._killed = threading.Event()
        self._started = False
        self._done = False
        self._t0 = math.inf
        self._speed = 1.0
        self._mono0 = 0.0
        self._wall_at_start = 0.0

    # -- time ----------------------------------------------------------------------------
    def _wall_now(self) -> float:
        """The wall clock as it was at the start, moved on by the monotonic clock."""
        return self._wall_at_start + (self.clock.monotonic() - self._mono0)

    def sim_now(self) -> float:
        """Rule 1."""
        return max(0.0, self._speed * (self._wall_now() - self._t0))

    def sim_time(self) -> float:
        """For a log line: the sim time now, up to the horizon."""
        return min(self.sim_now(), self.core.config.t_end)

    def _wall_of(self, t: float) -> float:
        """The monotonic instant of sim time ``t``."""
        return self._mono0 + (self._t0 + t / self._speed - self._wall_at_start)

    # -- the interface (under the lock) --------------------------------------------------
    def start(self, x0: list[float], ctl: Control) -> None:
        """Rule 2: broadcast x(0) and start the driver thread."""
        if ctl.t0 is None:
            raise AgentSetupError("the real-time start message carries no t0")
        self._t0, self._speed = ctl.t0, ctl.speed
        self._mono0, self._wall_at_start = self.clock.monotonic(), self.clock.wall()
        self._started = True
        self.publish_state(self.core.start(x0))
        threading.Thread(target=self._drive, name="realtime-driver", daemon=True).start()

    @property
    def outlives_coordinator(self) -> bool:
        """A started real-time run goes on to its horizon without the coordinator."""
        return self._started

    def timing(self) -> Timing:
        return Timing(self.lateness, self.delivery_delay, self.applied)

    def on_state(self, sender: str, msg: State) -> None:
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
        if outcome == CopyOutcome.APPLIED:
            if msg.seq > 1:  # the initial broadcasts are set-up, before t0
                self.delivery_delay.append(now - msg.t)
            self.applied.append((sender, msg.seq, now))
            if not core.running and core.ready:
                core.begin()
        elif outcome == CopyOutcome.REJECTED:
            self.refused_copy(sender, msg.seq)
        else:
            self.record_outcome(outcome, sender, msg.seq, msg.t, t_apply)
        # Wake the driver only if the plan now falls before the instant it sleeps until: a later
        # plan it finds when it wakes anyway (a thread switch per copy saved, most copies).
        plan = self.runtime.plan() if core.running else None
        if plan is not None and self._wall_of(plan.t) < self._wake_at:
            self._wake.set()

    def on_grant(self, grant: Grant) -> None:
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
                self._wake_at = math.inf if wake_at is None else wake_at
            if wake_at is None:
                break
            self.clock.wait(self._wake, max(0.0, wake_at - self.clock.monotonic()))
            self._wake.clear()
        if self._crash_report is not None:
            self.clock.wait(self._killed, KILL_WAIT_S)
            self.ctx.die()

    def _step(self) -> float | None:
        """Do what is due (rule 3, 4); the monotonic instant to wake at, or None when done."""
        core = self.core
        t_end = core.config.t_end
        while True:
            now = self.sim_now()
            if self.crash_at is not None and now >= self.crash_at:
                self._done = True
                self.crash(max(self.crash_at, core.t_ref))
                return None
            if now >= t_end:
                self._done = True
                self.ctx.report(core.finish(max(t_end, core.t_ref)))
                return None
            plan = self.runtime.plan() if core.running else None
            due = [t_end] + ([] if self.crash_at is None else [self.crash_at])
            if plan is None or plan.t > now:
                nxt = min([*due, *([] if plan is None else [plan.t])])
                return self._wall_of(nxt)
            t = max(now, core.t_ref)
            if plan.kind == EventKind.DELIVER:
                copy, outcome = self.runtime.deliver(t)  # now: it may have arrived after stamp + delay
                if outcome == CopyOutcome.APPLIED:
                    self.delivery_delay.append(t - copy.t)
                    self.applied.append((copy.sender, copy.seq, t))
                else:
                    self.record_outcome(outcome, copy.sender, copy.seq, copy.t, copy.t_apply)
                continue
            b = self.runtime.fire(t)
            self.lateness.append((t - plan.t) / self._speed)  # wall fired - wall planned
            self.publish_state(b)
            if core.restart_due():  # it fired late enough for psi to fall: core rule 9
                core.restart_psi()
