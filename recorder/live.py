"""The live view's core: what a running swarm shows a player, from the messages of the run.

Sans-io (the shell is :mod:`etswarm.recorder.live_server`): fed the decoded messages the bus delivers,
it answers with :class:`Frame` s, each a message for one Foxglove channel at a sim time. Rules:

1. Every accepted broadcast of agent i gives a frame on ``/agent/<i>/state`` (its seq, stamp,
   x_hat, wall and the gauge-transformed sigma_i x_hat, the quantity that reaches consensus: the
   recording's message on that topic, :mod:`etswarm.recorder.topics`) and one on
   ``/swarm`` (broadcasts so far, and the consensus error of the last broadcasts:
   max_i ||sigma_i x_hat_i - mean_j sigma_j x_hat_j||, or - w0 with a leader; docs/design.md).
2. A broadcast is accepted by the receivers' own rule (:func:`etswarm.agents.acceptance.refuse_wire_state`):
   a seq other than the agent's next, a wrong dimension, a stamp before its last or past the
   horizon is counted in ``/swarm``'s ``rejected`` and shown nowhere else.
3. Every fault record (a receiver's claim about its own inbox) adds to ``/faults``: copies
   dropped, delayed, stale in all, and the crashes, at the time it happened (a stale copy's
   apply time, else the stamp).
4. A summary (an agent's end of run) gives ``/agent/<i>/timing``: its broadcasts, and on the
   real-time clock its lateness and delivery delay (p50, p99, max, in ms).
5. Frames carry sim time in ns: the player's timeline is the run's, on every clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

import numpy as np

from etswarm.agents.acceptance import refuse_wire_state
from etswarm.bus.data import JSONValue
from etswarm.bus.messages import FaultMsg, SummaryMsg
from etswarm.bus.wire import State
from etswarm.recorder.schemas import SCHEMAS
from etswarm.topology.model import Topology

_add, _maximum = np.add, np.maximum
_FAULT_FIELD = {"drop": "dropped", "delay": "delayed", "stale": "stale", "crash": "crashed"}


class Frame:
    """One message for one channel: ``topic``, its JSON ``message``, at sim time ``t`` (s).

    A plain class, not a frozen dataclass: two are made per broadcast, and a dataclass's
    generated ``__init__`` (with ``object.__setattr__`` per field, frozen) runs interpreted.
    """

    __slots__ = ("message", "t", "topic")

    def __init__(self, topic: str, message: Mapping[str, object], t: float) -> None:
        self.topic: Final = topic
        self.message: Final = message
        self.t: Final = t

    @property
    def log_ns(self) -> int:
        return int(self.t * 1e9)


def schema_of(topic: str) -> dict[str, JSONValue]:
    """The JSON schema of a live channel: the recording's channel of the same topic has it too
    (Foxglove plots its numbers without configuration)."""
    return SCHEMAS[kind_of(topic)][1]


def kind_of(topic: str) -> str:
    """The kind of a live channel (its schema's key in :data:`etswarm.recorder.schemas.SCHEMAS`)."""
    if topic == "/swarm":
        return "swarm"
    if topic == "/faults":
        return "faults"
    return "timing" if topic.endswith("/timing") else "state"


def fault_time(kind: str, t: float, t_apply: float | None) -> float:
    """When a fault record's event happened: a stale copy was discarded at its apply time; a
    drop, a delay and a crash happened at the stamp."""
    return t_apply if kind == "stale" and t_apply is not None else t


def _quantiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    ms = np.asarray(values, dtype=np.float64) * 1e3
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


class LiveView:
    """What the live view shows of one run (rules at the top of this module).

    ``topology`` is the run's; ``t_end`` its horizon.
    """

    def __init__(self, topology: Topology, t_end: float) -> None:
        self.topology = topology
        self.t_end = t_end
        self.index = {a: i for i, a in enumerate(topology.agents)}
        self.sigma = topology.sigma.astype(np.float64)
        self.target = topology.consensus_target()
        self.gauged = np.zeros((topology.n, topology.dimension))  # sigma_i x_hat_i, last broadcast
        self.heard = np.zeros(topology.n, dtype=bool)
        self._all_heard = False
        self.last: dict[str, tuple[int, float]] = {}  # agent -> (seq, t) of its last broadcast
        self.broadcasts = 0
        self.rejected = 0
        self.faults: dict[str, int] = dict.fromkeys(_FAULT_FIELD.values(), 0)

    def topics(self) -> list[str]:
        """Every channel this view can write, in a stable order."""
        per_agent = [f"/agent/{a}/{what}" for a in self.topology.agents for what in ("state", "timing")]
        return ["/swarm", "/faults", *per_agent]

    def consensus_error(self) -> float:
        """Rule 1, over the agents heard from so far (NaN before any)."""
        # Once every agent is heard the rows are all of gauged: no masked copy. The largest
        # norm is the root of the largest squared norm (the root is monotone and correctly
        # rounded): one root instead of n, the same float as max(norm(rows - centre, axis=1)).
        # The reductions are the ufuncs' own: ndarray.mean and .max run numpy's Python wrappers
        # (_methods._mean, _amax) around these very calls, the same floats (issue 17).
        rows = self.gauged if self._all_heard else self.gauged[self.heard]
        if not len(rows):
            return math.nan
        centre = self.target if self.target is not None else _add.reduce(rows, axis=0) / len(rows)
        offset = rows - centre
        return float(np.sqrt(_maximum.reduce(_add.reduce(offset * offset, axis=1))))

    def on_state(self, agent: str, msg: State) -> list[Frame]:
        """Rules 1 and 2."""
        i = self.index.get(agent)
        seq, t = self.last.get(agent, (0, 0.0))
        why = None if i is not None else "not an agent of the run"
        why = why or refuse_wire_state(
            msg.seq, msg.x_hat, dimension=self.topology.dimension, last_seq=seq, t=msg.t,
            not_before=t, t_end=self.t_end,
        )  # fmt: skip
        if why is not None or i is None:
            self.rejected += 1
            return []
        self.last[agent] = (msg.seq, msg.t)
        self.broadcasts += 1
        gauged = self.sigma[i] * np.asarray(msg.x_hat, dtype=np.float64)
        self.gauged[i] = gauged
        if not self._all_heard:
            self.heard[i] = True
            self._all_heard = bool(self.heard.all())
        state = {"seq": msg.seq, "t": msg.t, "x_hat": list(msg.x_hat), "wall": msg.wall,
                 "sigma_x_hat": gauged.tolist()}  # fmt: skip
        swarm = {
            "t": msg.t, "broadcasts": self.broadcasts, "consensus_error": self.consensus_error(),
            "rejected": self.rejected, "agent": agent,
        }  # fmt: skip
        return [Frame(f"/agent/{agent}/state", state, msg.t), Frame("/swarm", swarm, msg.t)]

    def on_fault(self, receiver: str, msg: FaultMsg) -> list[Frame]:
        """Rule 3."""
        t = fault_time(msg.kind, msg.t, msg.t_apply)
        if receiver not in self.index or not math.isfinite(t) or not 0.0 <= t <= self.t_end:
            self.rejected += 1
            return []
        return [self.count_fault(receiver, msg.kind, t)]

    def count_fault(self, receiver: str, kind: str, t: float) -> Frame:
        """A fault record taken (``t``: when it happened): the running totals on ``/faults``."""
        self.faults[_FAULT_FIELD[kind]] += 1
        return Frame("/faults", {"t": t, **self.faults, "receiver": receiver}, t)

    def on_summary(self, agent: str, msg: SummaryMsg) -> list[Frame]:
        """Rule 4 (at the agent's end: its crash time or the horizon)."""
        if agent not in self.index:
            self.rejected += 1
            return []
        t = msg.crashed if msg.crashed is not None else self.t_end
        timing: dict[str, object] = {
            "broadcasts": msg.broadcasts, "lateness_ms": _quantiles(msg.lateness),
            "delivery_delay_ms": _quantiles(msg.delivery_delay), "crashed": msg.crashed,
        }  # fmt: skip
        return [Frame(f"/agent/{agent}/timing", timing, min(max(t, 0.0), self.t_end))]
