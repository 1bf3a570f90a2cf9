"""The sans-io agent core: one agent's state machine, told the time, answering with actions.

Rules (the core enforces them; the shells only move bytes and clocks):

1. ``start(x0)`` happens once and returns the broadcast of x(0) at t = 0 (the paper's
   t_1 = 0). Until ``begin()`` the agent does not move (its input is zero) and has no plan.
2. ``receive(t, sender, seq, x_hat)`` applies a neighbour's broadcast at local time t:
   the state flows in closed form to t, the neighbour's copy is replaced, and the input and
   the plan are recomputed. A message from a non-neighbour, with a wrong dimension,
   non-finite numbers, or a seq not above the last one seen from that sender is rejected:
   ``receive`` returns False, counts it in ``rejected`` and changes nothing.
3. ``begin()`` lets the agent move: normally once it holds every neighbour's initial
   broadcast (``ready``); a neighbour still missing (only under faults) is left out of the
   input until its first broadcast arrives.
4. ``fire(t)`` flows to t, sets x_hat := x (so e = 0), increments seq and returns the
   broadcast. After a broadcast F(0) = -theta g - psi < 0, so no agent fires twice at one t.
5. ``next_event_time`` is the exact trigger instant of the current interval
   (:func:`agents.law.trigger_time`), ``t`` itself when a neighbour's broadcast made F > 0,
   or ``math.inf`` when it does not fall before the horizon.
6. Time never goes backwards: every t passed in must be at least the last one.
7. ``finish(t)`` flows to t and returns the agent's report; the core accepts nothing after.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from agents.config import AgentConfig
from agents.law import Interval, trigger_time
from topology.model import FloatArray


@dataclass(frozen=True)
class Broadcast:
    """Agent ``agent``'s broadcast number ``seq`` (1, 2, ...) of ``x_hat`` at sim time ``t``."""

    agent: str
    seq: int
    t: float
    x_hat: FloatArray


@dataclass
class AgentReport:
    """What an agent knows of its own run (DESIGN section 3, per-agent parts of the summary)."""

    agent: str
    broadcasts: int
    trigger_times: list[float]
    final_state: list[float]
    psi: float
    saturated_until: float
    rejected: int
    received: int

    @property
    def min_inter_event(self) -> float | None:
        """Shortest time between two consecutive broadcasts (None with fewer than two)."""
        t = self.trigger_times
        return min((b - a for a, b in itertools.pairwise(t)), default=None)


class ProtocolViolation(RuntimeError):
    """A shell drove the core against its rules (a bug in the shell, never bad input)."""


@dataclass
class _Neighbour:
    index: int
    seq: int = 0
    present: bool = False


@dataclass
class AgentCore:
    """The state machine of one agent (rules at the top of this module).

    Pass ``trace=[]`` to collect ``(t, x, u_hat)`` at every input change (for the figures).
    """

    config: AgentConfig
    t_ref: float = 0.0
    x: FloatArray = field(init=False)
    x_hat: FloatArray = field(init=False)
    psi: float = field(init=False)
    seq: int = 0
    rejected: int = 0
    received: int = 0
    trigger_times: list[float] = field(default_factory=list)
    saturated_until: float = 0.0
    trace: list[tuple[float, FloatArray, FloatArray]] | None = None
    _started: bool = False
    _running: bool = False
    _finished: bool = False

    def __post_init__(self) -> None:
        c = self.config
        d = c.dimension
        self.x = np.zeros(d)
        self.x_hat = np.zeros(d)
        self.psi = c.protocol.psi0
        self._nb = {j: _Neighbour(k) for k, j in enumerate(c.neighbours)}
        self._abs = c.weights * np.asarray(c.signs, dtype=np.float64).reshape(-1, 1, 1)
        abs_in = c.input_weights * np.asarray(c.input_signs, dtype=np.float64).reshape(-1, 1, 1)
        self._abs_in_sum = abs_in.sum(axis=0) if len(c.input_signs) else np.zeros((d, d))
        # u_hat = sum_l B_il w_l - (sum_j |A_ij| + sum_l |B_il|) x_hat_i + sum_j A_ij x_hat_j
        self._drive = (
            np.einsum("lij,lj->i", c.input_weights, c.input_values) if len(c.input_signs) else np.zeros(d)
        )
        k = len(c.neighbours)
        # u_hat = drive + [-(sum_j |A_ij| + sum_l |B_il|) | A_i1 ... A_ik] @ [x_hat_i; x_hat_j...]:
        # one matrix-vector product per replan (the hot path of every shell).
        self._gather = np.zeros((d, (k + 1) * d))
        self._gather[:, :d] = -(self._abs.sum(axis=0) + self._abs_in_sum)
        self._gather[:, d:] = c.weights.transpose(1, 0, 2).reshape(d, k * d)
        self._stack = np.zeros((k + 1) * d)
        self._missing = k
        self._present = np.zeros(k, dtype=bool)
        self.u_hat = np.zeros(d)
        self._s = np.zeros(d)
        self._saturated = False
        self._interval = self._make_interval()
        self._plan = math.inf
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
            planned = trigger_time(self._interval, self._plan_from, self.config.t_end)
            self._plan = math.inf if planned is None else planned
            self._plan_from = None
        return self._plan

    # -- inputs --------------------------------------------------------------------------
    def start(self, x0: FloatArray) -> Broadcast:
        """Take x(0) and return the broadcast at t = 0 (rule 1)."""
        if self._started:
            raise ProtocolViolation(f"agent {self.agent}: started twice")
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != (self.config.dimension,) or not np.all(np.isfinite(x0)):
            raise ProtocolViolation(f"agent {self.agent}: x0 must be {self.config.dimension} finite floats")
        self._started = True
        self.x = x0.copy()
        return self._broadcast(0.0)

    def begin(self) -> None:
        """Start moving with whatever neighbours are present (rule 3)."""
        self._require_started()
        self._running = True
        self._set_input(self.t_ref)

    def receive(self, t: float, sender: str, seq: int, x_hat: FloatArray) -> bool:
        """Apply a neighbour's broadcast at local time ``t`` (rule 2); False if rejected."""
        self._require_started()
        nb = self._nb.get(sender)
        values = np.asarray(x_hat, dtype=np.float64)
        if (
            nb is None
            or seq <= nb.seq
            or values.shape != (self.config.dimension,)
            or not all(map(math.isfinite, values.tolist()))
        ):
            self.rejected += 1
            return False
        self._advance(t)
        nb.seq = seq
        d = self.config.dimension
        self._stack[(nb.index + 1) * d : (nb.index + 2) * d] = values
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
        out = self._broadcast(t)
        self._set_input(t)
        return out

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
            final_state=self.x.tolist(),
            psi=self.psi,
            saturated_until=self.saturated_until,
            rejected=self.rejected,
            received=self.received,
        )

    # -- internals -----------------------------------------------------------------------
    def _require_started(self) -> None:
        if not self._started or self._finished:
            raise ProtocolViolation(f"agent {self.agent}: not running")

    def _broadcast(self, t: float) -> Broadcast:
        self.seq += 1
        self.x_hat = self.x.copy()
        self.trigger_times.append(t)
        return Broadcast(self.agent, self.seq, t, self.x_hat.copy())

    def _advance(self, t: float) -> None:
        if t < self.t_ref:
            raise ProtocolViolation(f"agent {self.agent}: time went back from {self.t_ref!r} to {t!r}")
        tau = t - self.t_ref
        if tau > 0.0:
            self.psi = self._interval.psi(tau)
            self.x = self.x + self._s * tau
            self.t_ref = t

    def _set_input(self, t: float) -> None:
        """Recompute u_hat from the copies held (eqs. 7 / 17) and plan the next trigger."""
        if self._saturated:
            self.saturated_until = t
        d = self.config.dimension
        self._stack[:d] = self.x_hat
        if self._missing == 0:
            self.u_hat = self._drive + self._gather @ self._stack
        else:
            # Only under faults: leave out every neighbour not heard from yet (both its terms).
            cols = np.concatenate([np.ones(d, dtype=bool), np.repeat(self._present, d)])
            degree = self._abs[self._present].sum(axis=0) + self._abs_in_sum
            pull = self._gather[:, d:][:, cols[d:]] @ self._stack[d:][cols[d:]]
            self.u_hat = self._drive - degree @ self.x_hat + pull
        level = self.config.protocol.saturation
        u = self.u_hat.tolist()
        s = [level if v > level else -level if v < -level else v for v in u]
        self._saturated = s != u
        self._s = np.array(s)
        self._interval = self._make_interval(u, s)
        if self.trace is not None:
            self.trace.append((t, self.x.copy(), self.u_hat.copy()))
        self._plan_from = t  # the plan is due; see next_event_time

    def _make_interval(self, u: list[float] | None = None, s: list[float] | None = None) -> Interval:
        p = self.config.protocol
        u = self.u_hat.tolist() if u is None else u
        s = self._s.tolist() if s is None else s
        e0 = (self.x_hat - self.x).tolist()
        a = b = c = g = 0.0
        for sk, ek, uk in zip(s, e0, u, strict=True):
            a += sk * sk
            b += ek * sk
            c += ek * ek
            g += uk * sk
        return Interval(
            a=a,
            b=-2.0 * b,
            c=c,
            g=p.rho * g,
            psi0=self.psi,
            gain=self.config.gain,
            theta=p.theta,
            beta=p.beta,
            delta=p.delta,
        )
