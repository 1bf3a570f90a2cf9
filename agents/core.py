"""The sans-io agent core: one agent's state machine, told the time, answering with actions.

Rules (the core enforces them; the shells only move bytes and clocks):

1. ``start(x0)`` happens once and returns the broadcast of x(0) at t = 0 (the paper's
   t_1 = 0). Until ``begin()`` the agent does not move (its input is zero) and has no plan.
2. ``receive(t_apply, sender, seq, x_hat)`` applies a neighbour's broadcast at local time
   ``t_apply`` (the time the copy is applied, which under a delay is later than its stamp):
   the state flows in closed form to it, the neighbour's copy is replaced, and the input and
   the plan are recomputed. A copy the acceptance rule refuses (:mod:`etswarm.agents.acceptance`:
   a non-neighbour, a wrong dimension, non-finite numbers, a seq not above the last one
   applied from that sender) is rejected: ``receive`` returns False, counts it in
   ``rejected`` and changes nothing.
3. ``begin()`` lets the agent move: normally once it holds every neighbour's initial
   broadcast (``ready``); a neighbour still missing (only under faults) is left out of the
   input until its first broadcast arrives.
4. ``fire(t)`` flows to t, sets x_hat := x (so e = 0), increments seq and returns the
   broadcast. After a broadcast the dynamic law's F(0) = -theta g - psi < 0, so no agent fires
   twice at one t (each law says why it cannot either).
5. ``next_event_time`` is the law's exact next firing on the current interval
   (:mod:`etswarm.agents.laws.base`, rule 4: for the paper's law
   :func:`etswarm.agents.law.trigger_time`), ``t`` itself when a neighbour's broadcast made F > 0,
   or ``math.inf`` when it does not fall before the horizon. With ``max_silence`` T it is at
   the latest T after the last broadcast (a keepalive, counted in ``keepalives``).
   ``earliest_fire()`` is a lower bound on it whatever the neighbours broadcast from now on (the
   seam's rule 5, with the keepalive).
6. Time never goes backwards: every t passed in must be at least the last one.
7. ``finish(t)`` flows to t and returns the agent's report; the core accepts nothing after
   (a crash is a finish at the crash time).
8. ``since_saturation`` holds ``(t, x, s)`` at every input change since the agent's input was
   last saturated: enough to give its state exactly at any time from its own ``saturated_until``
   on (:func:`etswarm.agents.report.state_at`), hence at T_sf, for the gauge drift. The core
   keeps them as C doubles (56 bytes a point at d = 3, against 384 as tuples of floats): a long
   run, or one whose inter-event times collapse, holds a few million of them.
9. ``restart_psi`` is for clocks that can fire late (real time): the paper's Lemma keeps
   psi > 0 only while every trigger fires on time; an agent that woke late (a paused process)
   can find psi <= 0 after its broadcast, when F(0) = -theta g - psi >= 0 would make it fire
   again at once, and again. The shell then (``restart_due()``) restarts psi at psi0 and counts it.
10. The law (psi, the trigger function, its crossing) is the agent's :class:`TriggerLaw`, made
    from its configuration (:func:`etswarm.agents.laws.registry.make_law`); the core tells it
    every interval, flow and broadcast (the seam's rules 1 to 3) and knows nothing else of it.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable
from typing import Final

from etswarm.agents.acceptance import state_acceptable
from etswarm.agents.config import AgentConfig, Vector
from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.laws.registry import make_law
from etswarm.agents.lookahead import earliest_firing, row_sums
from etswarm.agents.report import AgentReport, FlowPoint, flow_points
from etswarm.agents.vectors import InputRows, dot, float_vector, flow, matvec, saturate

TracePoint = tuple[float, Vector, Vector]  # (t, x, u_hat) at an input change

# Vectors are tuples of floats: an agent process imports no numpy, and for d of a few
# entries plain floats are as fast as arrays (and faster in a process that just woke up).


class Broadcast:
    """Agent ``agent``'s broadcast number ``seq`` (1, 2, ...) of ``x_hat`` at sim time ``t``.

    Immutable, compared by value. A plain class, not a frozen dataclass: one is made per
    event, and a dataclass's generated ``__init__`` runs as interpreted Python.
    """

    __slots__ = ("agent", "seq", "t", "x_hat")

    def __init__(self, agent: str, seq: int, t: float, x_hat: Vector) -> None:
        self.agent: Final = agent
        self.seq: Final = seq
        self.t: Final = t
        self.x_hat: Final = x_hat

    def _fields(self) -> tuple[str, int, float, Vector]:
        return (self.agent, self.seq, self.t, self.x_hat)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Broadcast) and self._fields() == other._fields()

    def __hash__(self) -> int:
        return hash(self._fields())

    def __repr__(self) -> str:
        return f"Broadcast(agent={self.agent!r}, seq={self.seq!r}, t={self.t!r}, x_hat={self.x_hat!r})"


class ProtocolViolation(Exception):
    """A shell drove the core against its rules (a bug in the shell, never bad input)."""


class _Neighbour:
    def __init__(self, index: int) -> None:
        self.index = index
        self.seq = 0  # the last seq applied from it
        self.applied = 0  # copies applied from it


class AgentCore:
    """The state machine of one agent (rules at the top of this module).

    Pass ``trace=True`` to collect ``(t, x, u_hat)`` at every input change (for the figures),
    kept as C doubles like ``since_saturation`` and read as a list from :attr:`trace`.
    A plain class, not a dataclass: the compiled kernel builds a thousand per run, and a
    dataclass's generated ``__init__`` runs as interpreted Python.
    """

    def __init__(
        self, config: AgentConfig, max_silence: float | None = None, trace: bool = False
    ) -> None:
        self.config = config
        self.max_silence = max_silence
        self._trace: array[float] | None = array("d") if trace else None  # each [t, *x, *u_hat]
        self.t_ref = 0.0
        self.seq = 0
        self.rejected = 0
        self.received = 0
        self.keepalives = 0
        self.psi_restarts = 0
        self.trigger_times: list[float] = []
        self._flow: array[float] = array("d")  # since_saturation's points, each [t, *x, *s] (rule 8)
        self.saturated_until = 0.0
        self._started = False
        self._running = False
        self._finished = False
        c = config
        d = c.dimension
        zeros = (0.0,) * d
        self.x: Vector = zeros
        self.x_hat: Vector = zeros
        self.law: TriggerLaw = make_law(c)
        self._nb = {j: _Neighbour(k) for k, j in enumerate(c.neighbours)}
        self._stamps = [0.0] * len(c.neighbours)  # the lookahead's: each last applied copy's stamp
        self._row_sums = row_sums(c.weights)
        rows = InputRows(c.weights, c.signs, c.input_weights, c.input_signs, c.input_values, d)
        self._rows = rows
        self._drive, self._gather = rows.drive, rows.gather
        # The plain floats of the hot path, read once (the config is a Python object).
        p = c.protocol
        self._d, self._t_end, self._level = d, float(c.t_end), float(p.saturation)
        self._rho = float(p.rho)
        self._stack = [0.0] * ((len(c.neighbours) + 1) * d)
        self._missing = len(c.neighbours)
        self._present = [False] * len(c.neighbours)
        self.u_hat: Vector = zeros
        self._s: Vector = zeros
        self._saturated = False
        self._start_interval(0.0)
        self._plan = math.inf
        self._trigger = math.inf
        self._plan_from: float | None = None

    # -- queries -------------------------------------------------------------------------
    @property
    def agent(self) -> str:
        """This agent's id."""
        return self.config.agent

    @property
    def ready(self) -> bool:
        """True once every neighbour's initial broadcast has arrived."""
        return self._missing == 0

    @property
    def running(self) -> bool:
        """True between ``begin()`` and ``finish()``."""
        return self._running

    @property
    def next_event_time(self) -> float:
        """The planned trigger instant (``math.inf``: none before the horizon).

        Computed on first read after the input changed, so that a shell can send a broadcast
        before paying for the plan that follows it (the plan is the same either way).
        """
        if self._plan_from is not None:
            t_end = self._t_end
            self._trigger = self._plan = self.law.next_trigger(t_end)
            if self.max_silence is not None:
                keepalive = self.trigger_times[-1] + self.max_silence
                if keepalive < self._plan and keepalive <= t_end:
                    self._plan = keepalive
            self._plan_from = None
        return self._plan

    def next_event_time_of_law(self) -> float:
        """The law's next firing alone, without a keepalive (``math.inf``: none)."""
        self.next_event_time  # noqa: B018 (brings the plan up to date)
        return self._trigger

    def earliest_fire(self) -> float:
        """A lower bound on the agent's next firing whatever its neighbours broadcast from now on,
        the keepalive included (:func:`etswarm.agents.lookahead.earliest_firing`)."""
        return earliest_firing(self)

    @property
    def since_saturation(self) -> list[FlowPoint]:
        """``(t, x, s)`` at every input change since the input was last saturated (rule 8)."""
        return flow_points(self._flow, self._d)

    @property
    def trace(self) -> list[TracePoint] | None:
        """``(t, x, u_hat)`` at every input change, when traced; None otherwise."""
        return None if self._trace is None else flow_points(self._trace, self._d)

    @property
    def psi(self) -> float | None:
        """The law's internal variable now (psi of the dynamic law), or None for a law without one."""
        return self.law.internal()

    def restart_due(self) -> bool:
        """Whether a late firing left the law's internal variable out of its invariant (rule 9)."""
        return self.law.restart_due()

    def last_applied(self, sender: str) -> int:
        """The seq of the last copy applied from neighbour ``sender`` (0: none)."""
        return self._nb[sender].seq

    def applied_from(self) -> dict[str, int]:
        """Copies applied from each neighbour."""
        return {j: nb.applied for j, nb in self._nb.items()}

    # -- inputs --------------------------------------------------------------------------
    def start(self, x0: Iterable[float]) -> Broadcast:
        """Take x(0) and return the broadcast at t = 0 (rule 1)."""
        if self._started:
            raise ProtocolViolation(f"agent {self.agent}: started twice")
        values = float_vector(x0)
        d = self.config.dimension
        if values is None or not state_acceptable(1, values, d, 0):
            raise ProtocolViolation(f"agent {self.agent}: x0 must be {self.config.dimension} finite floats")
        self._started = True
        self.x = values
        return self._broadcast(0.0)

    def begin(self) -> None:
        """Start moving with whatever neighbours are present (rule 3)."""
        self._require_started()
        self._running = True
        self._set_input(self.t_ref)

    def receive(
        self, t_apply: float, sender: str, seq: int, x_hat: Iterable[float], stamp: float = -1.0
    ) -> bool:
        """Apply a neighbour's broadcast at local time ``t_apply`` (rule 2); False if rejected.
        ``stamp`` is the broadcast's sim time when a delay made it earlier than ``t_apply`` (for the
        lookahead: the sender's state moves on from there)."""
        self._require_started()
        nb = self._nb.get(sender)
        d = self._d
        values = float_vector(x_hat) if nb is not None else None
        if nb is None or values is None or not state_acceptable(seq, values, d, nb.seq):
            self.rejected += 1
            return False
        t = t_apply
        self._advance(t)
        nb.seq = seq
        nb.applied += 1
        self._stamps[nb.index] = t if stamp < 0.0 else stamp
        stack, at = self._stack, (nb.index + 1) * d
        for k in range(d):
            stack[at + k] = values[k]
        if not self._present[nb.index]:
            self._present[nb.index] = True
            self._missing -= 1
        self.received += 1
        if self._running:
            self._set_input(t)
        return True

    def fire(self, t: float) -> Broadcast:
        """Broadcast at ``t`` (rule 4)."""
        self._require_started()
        if not self._running:
            raise ProtocolViolation(f"agent {self.agent}: fire before begin")
        self._advance(t)
        # A firing before the law's trigger instant is a keepalive (a trigger due at the same
        # instant counts as a trigger).
        if self.max_silence is not None and t < self.next_event_time_of_law():
            self.keepalives += 1
        out = self._broadcast(t)
        self._set_input(t)
        return out

    def restart_psi(self) -> None:
        """Set psi back to psi0 at the current time (rule 9): only when a late firing let it fall
        to zero or below, which the trigger of eq. (9) never allows when it fires on time."""
        self._require_started()
        self.law.restart()
        self.psi_restarts += 1
        self._start_interval(self.t_ref)
        self._plan_from = self.t_ref

    def finish(self, t: float) -> AgentReport:
        """Flow to ``t`` and report (rule 7)."""
        self._require_started()
        self._advance(t)
        if self._saturated:
            self.saturated_until = t
        self._running = False
        self._finished = True
        self._plan = math.inf
        self._plan_from = None
        return AgentReport(
            agent=self.agent,
            broadcasts=self.seq,
            trigger_times=list(self.trigger_times),
            final_state=list(self.x),
            psi=self.psi,
            saturated_until=self.saturated_until,
            rejected=self.rejected,
            received=self.received,
            keepalives=self.keepalives,
            psi_restarts=self.psi_restarts,
            finished_at=t,
            since_saturation=self.since_saturation,
        )

    # -- internals -----------------------------------------------------------------------
    def _require_started(self) -> None:
        if not self._started or self._finished:
            raise ProtocolViolation(f"agent {self.agent}: not running")

    def _broadcast(self, t: float) -> Broadcast:
        self.seq += 1
        self.x_hat = self.x
        self.trigger_times.append(t)
        self.law.fired(t)
        return Broadcast(self.agent, self.seq, t, self.x_hat)

    def _advance(self, t: float) -> None:
        if t < self.t_ref:
            raise ProtocolViolation(f"agent {self.agent}: time went back from {self.t_ref!r} to {t!r}")
        tau = t - self.t_ref
        if tau > 0.0:
            self.law.advance(tau)
            self.x = flow(self.x, self._s, tau)
            self.t_ref = t

    def _set_input(self, t: float) -> None:
        """Recompute u_hat from the copies held (eqs. 7 / 17) and mark the plan due."""
        if self._saturated:
            self.saturated_until = t
        d = self._d
        stack = self._stack
        x_hat = self.x_hat
        for k in range(d):
            stack[k] = x_hat[k]
        if self._missing == 0:
            drive, gather = self._drive, self._gather
            u = [drive[r] + dot(gather[r], stack) for r in range(d)]
        else:
            # Only under faults: leave out every neighbour not heard from yet (both its terms).
            present = [k for k, here in enumerate(self._present) if here]
            degree = self._rows.degree_of(present)
            u = [dr - dot(row, stack) for dr, row in zip(self._drive, degree, strict=True)]  # x_hat_i
            for k in present:
                pull = matvec(self.config.weights[k], stack[(k + 1) * d : (k + 2) * d])
                u = [a + b for a, b in zip(u, pull, strict=True)]
        s = saturate(u, self._level)
        self._saturated = s != u
        self.u_hat = tuple(u)
        self._s = tuple(s)
        if not self._saturated:
            flow_record = self._flow
            flow_record.append(t)
            flow_record.extend(self.x)
            flow_record.extend(self._s)
        elif len(self._flow):
            del self._flow[:]  # its end, a later input change, starts the record
        self._start_interval(t)
        trace = self._trace
        if trace is not None:
            trace.append(t)
            trace.extend(self.x)
            trace.extend(self.u_hat)
        self._plan_from = t  # the plan is due; see next_event_time

    def _start_interval(self, t: float) -> None:
        """Open the law's interval at ``t`` from the current x, x_hat and input (seam rule 1)."""
        a = b = c = g = 0.0
        s, x_hat, x, u_hat = self._s, self.x_hat, self.x, self.u_hat
        for k in range(len(s)):  # an index loop: the compiled kernel runs it on C doubles
            sk = s[k]
            ek = x_hat[k] - x[k]
            a += sk * sk
            b += ek * sk
            c += ek * ek
            g += u_hat[k] * sk
        self.law.start_interval(t, a, -2.0 * b, c, self._rho * g)
