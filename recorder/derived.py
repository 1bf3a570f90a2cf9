"""The derived x(t) channels: each agent's state at every change of its input, from the broadcasts.

Between two events that touch agent i its input is constant, so x_i is piecewise linear and its
breakpoints are those events. Replaying the recorded broadcasts through the law
(:mod:`etswarm.recorder.replay`, each receiver applying what its fault records say it applied; on the
real-time clock each agent's own log of applied copies) gives x_i exactly there: the same
floats as ``etswarm.coordinator.simulate``'s traces on the exact and virtual clocks. The recorder writes
them at the end of the run on ``/agent/<id>/x`` (``etswarm.DerivedX``): one record per input
change and one at the agent's end (its crash or the horizon), so a player that draws straight
lines between records draws x(t) exactly.

Bounded: the inputs are kept during the run only while they can give at most ``MAX_X_RECORDS``
records (100,000: about 5 s to replay and write here; the launcher gives the recorder 15 s to
leave after the run), and the replay runs only if the bound on its
records (each broadcast changes the input of its sender and of each neighbour) is within it.
Past it, or when the replay disagrees with a recorded broadcast, no x(t) is written and
``/log`` says why (`etswarm report` replays any recording).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from etswarm.agents.core import ProtocolViolation
from etswarm.bus.messages import SummaryMsg
from etswarm.recorder.records import FaultRecord, StateRecord, XRecord
from etswarm.recorder.replay import Replay, replay, replay_applied
from etswarm.topology.model import Topology

MAX_X_RECORDS = 100_000


@dataclass
class Derived:
    """What the replay gives: ``records`` as (agent, t, message) in time order, and one line
    saying what was derived or why not (``ok`` False: nothing was)."""

    records: list[tuple[str, float, XRecord]]
    line: str
    ok: bool


@dataclass
class XInputs:
    """What the replay needs, kept as the run is recorded (bounded: module docstring)."""

    topology: Topology
    realtime: bool
    limit: int = MAX_X_RECORDS
    states: list[tuple[str, StateRecord]] = field(default_factory=list)
    faults: list[FaultRecord] = field(default_factory=list)
    applied: dict[str, list[tuple[str, int, float]]] = field(default_factory=dict)
    crashed: dict[str, float] = field(default_factory=dict)
    over: str | None = None  # why the inputs are no longer kept

    def __post_init__(self) -> None:
        self._index = {a: i for i, a in enumerate(self.topology.agents)}
        self._kept = 0

    def _keep(self, n: int) -> bool:
        self._kept += n
        if self.over is None and self._kept > self.limit:
            self.over = f"more than {self.limit:,} broadcasts, fault records and applied copies to replay"
            self.states, self.faults, self.applied = [], [], {}
        return self.over is None

    def state(self, agent: str, seq: int, t: float, x_hat: list[float]) -> None:
        if agent in self._index and self._keep(1):
            self.states.append((agent, {"seq": seq, "t": t, "x_hat": x_hat}))

    def fault(self, record: FaultRecord) -> None:
        if self._keep(1):
            self.faults.append(record)

    def summary(self, agent: str, msg: SummaryMsg) -> None:
        if msg.crashed is not None:
            self.crashed[agent] = msg.crashed
        if self.realtime and agent in self._index and self._keep(len(msg.applied)):
            self.applied[agent] = [(str(s), int(q), float(t)) for s, q, t in msg.applied]

    def _bound(self) -> int:
        """At most this many records: one per input change (the sender's and each neighbour's
        per broadcast, or each applied copy on the real-time clock) and one at each end."""
        topology = self.topology
        if self.realtime:
            return len(self.states) + sum(len(v) for v in self.applied.values()) + 2 * topology.n
        degree = [len(topology.neighbours(i)) for i in range(topology.n)]
        return sum(1 + degree[self._index[a]] for a, _ in self.states) + 2 * topology.n

    def derive(self, t_end: float, max_silence: float | None) -> Derived:
        """Replay and give the records (or say why not)."""
        if self.over is not None:
            return Derived([], f"x(t) not derived: {self.over}, over the limit of {self.limit:,}", False)
        bound = self._bound()
        if bound > self.limit:
            return Derived([], f"x(t) not derived: up to {bound:,} records, over the limit of {self.limit:,}",
                           False)  # fmt: skip
        try:
            if self.realtime:
                rep = replay_applied(
                    self.topology, self.states, self.applied, t_end, self.crashed, max_silence
                )
            else:
                rep = replay(self.topology, self.states, t_end, self.faults, max_silence)
        except (ValueError, ProtocolViolation) as exc:
            return Derived([], f"x(t) not derived: cannot replay the broadcasts: {exc}", False)
        if rep.mismatches:
            why = f"the replay disagreed with {rep.mismatches} recorded broadcast(s)"
            return Derived([], f"x(t) not derived: {why}", False)
        records = x_records(self.topology, rep)
        agents = len({a for a, _, _ in records})
        return Derived(records, f"x(t) of {agents} agents: {len(records)} records on /agent/*/x, replayed "
                                "from the recorded broadcasts through the law", True)  # fmt: skip


def x_records(topology: Topology, rep: Replay) -> list[tuple[str, float, XRecord]]:
    """Every agent's trace and end point as (agent, t, message), sorted by time (then agent order)."""
    out: list[tuple[float, int, int, str, XRecord]] = []
    for i, (report, trace) in enumerate(zip(rep.reports, rep.traces, strict=True)):
        sigma = float(topology.sigma[i])
        points = [(t, list(x), list(u)) for t, x, u in trace]
        if points and report.finished_at > points[-1][0]:
            points.append((report.finished_at, list(report.final_state), points[-1][2]))
        for k, (t, x, u) in enumerate(points):
            msg: XRecord = {"t": t, "x": x, "sigma_x": [sigma * v for v in x], "u_hat": u}
            out.append((t, i, k, report.agent, msg))
    out.sort(key=lambda r: r[:3])
    return [(agent, t, msg) for t, _, _, agent, msg in out]
