"""What the recorder writes for each message it takes, and when (the node decides what it takes).

- **Topics** are stable (:mod:`etswarm.recorder.topics`).
- **Log time** is the message's sim time in ns (MCAP's "when it happened"): a state's and a
  fault record's stamp (a stale copy: its apply time), a grant's time, a summary's end (its
  crash or the horizon), 0 for ``start`` and the horizon for ``stop`` and ``done``. A message
  without a sim time of its own (a plan, a real-time ``kill``, a refused message, a line of the
  recorder's log) gets the recording's sim time so far: the largest log time before it. The
  same on both clocks: on the real-time clock a stamp is the sender's sim time.
- **Publish time** is the recorder's receive time (the router's stamp), ns since the epoch; the
  sender's wall time stays in the message's ``wall``.
- **Derived channels**, computed here from what was taken: ``/swarm``, ``/faults`` and
  ``/agent/<id>/timing`` as the live view shows them (:class:`etswarm.recorder.live.LiveView`, fed the
  same messages), ``sigma_x_hat`` in each state, and at the end ``/agent/<id>/x``
  (:mod:`etswarm.recorder.derived`).
- **/log** (``foxglove.Log``): the start, each refusal (the first ``MAX_LOGGED_REFUSALS``;
  every one is on its ``<topic>/rejected`` channel), each agent's end-of-run line from its
  summary (the facts the agent prints in its own log), the verification, the fault records
  that disagree with the summaries, x(t), and why a recording broke off (name ``recorder``);
  and each agent's own lines off ``agent/<id>/log`` (name ``agent/<id>``, at the line's sim
  time, or the recording's so far for a line before the start; publish time: its receipt).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import cast

from etswarm.bus.data import JSONValue
from etswarm.bus.keys import KeyParts
from etswarm.bus.messages import FaultMsg, LogMsg, SummaryMsg
from etswarm.bus.wire import Control, Grant, State, as_dict
from etswarm.recorder.derived import XInputs
from etswarm.recorder.live import LiveView, fault_time
from etswarm.recorder.mcap_writer import RecordingWriter
from etswarm.recorder.records import FaultRecord, Verdict
from etswarm.recorder.schemas import ERROR, INFO, WARNING
from etswarm.recorder.topics import CONTROL, FAULT_RECORDS, GRANTS, LOG, agent_topic, rejected_topic, sim_ns
from etswarm.topology.model import Topology

MAX_LOGGED_REFUSALS = 100
_DERIVED = {"derived": "computed by the recorder from the recorded messages, as the live view shows them"}
_REPLAYED = {"derived": "replayed from the recorded broadcasts through the law (recorder/derived.py)"}
_LEVELS = {"info": INFO, "warning": WARNING, "error": ERROR}  # an agent's log line's level, as foxglove's


class Timeline:
    """Writes the run onto ``writer`` (module docstring). ``topology`` None (``why``: it does not
    load): no derived channels."""

    def __init__(
        self, writer: RecordingWriter, run: dict[str, JSONValue], topology: Topology | None, why: str = ""
    ) -> None:
        self.writer = writer
        self.t_end = float(run["t_end"])  # type: ignore[arg-type]  # a number: fetch_run checked it
        self.realtime = run.get("clock") == "realtime"
        self.now = 0  # the recording's sim time so far (ns)
        self.refusals = 0
        self.stopped_logging = False
        self.view = LiveView(topology, self.t_end) if topology is not None else None
        self.inputs = XInputs(topology, self.realtime) if topology is not None else None
        document = run.get("topology")
        name = document.get("name") if isinstance(document, dict) else None
        agents = run["agents"]
        n = len(agents) if isinstance(agents, list) else 0
        self.log(INFO, f"recording run {run.get('run_id')}: {name} ({n} agents), "
                       f"{run.get('clock')} clock, t_end {self.t_end:g}", 0.0)  # fmt: skip
        if topology is None:
            self.log(WARNING, f"no derived channels: the run's topology does not load ({why})", 0.0)

    # -- writing ---------------------------------------------------------------------------
    def _add(self, topic: str, kind: str, data: Mapping[str, object], log_ns: int, wall_ns: int, seq: int = 0,
             derived: dict[str, str] | None = None) -> None:  # fmt: skip
        if derived is not None:
            self.writer.channel(topic, kind, derived)
        self.now = max(self.now, log_ns)
        self.writer.add(topic, kind, data, log_ns, wall_ns, seq)

    def log(self, level: int, text: str, t: float | None = None, name: str = "recorder",
            wall_ns: int | None = None) -> None:  # fmt: skip
        """One foxglove.Log line at sim time ``t`` (None: the recording's sim time so far),
        received at ``wall_ns`` (None: now)."""
        log_ns = self.now if t is None else sim_ns(t, self.t_end)
        line = {"timestamp": {"sec": log_ns // 10**9, "nsec": log_ns % 10**9}, "level": level,
                "message": text, "name": name, "file": "", "line": 0}  # fmt: skip
        self._add(LOG, "log", line, log_ns, time.time_ns() if wall_ns is None else wall_ns)

    def agent_log(self, agent: str, msg: LogMsg, wall_ns: int) -> None:
        """A line of an agent's own log (``agent/<id>/log``), taken by the node."""
        self.log(_LEVELS[msg.level], msg.text, msg.t, f"agent/{agent}", wall_ns)

    # -- what the node took ----------------------------------------------------------------
    def state(self, agent: str, msg: State, wall_ns: int, rejected: int) -> None:
        """An accepted broadcast: the state with sigma_x_hat (the live view's frame), then /swarm."""
        log_ns = sim_ns(msg.t, self.t_end)
        frames = []
        if self.view is not None:
            self.view.rejected = rejected  # /swarm counts the recorder's refusals
            frames = self.view.on_state(agent, msg)  # none for an agent not of the run
        data = frames[0].message if frames else as_dict(msg)
        self._add(agent_topic(agent, "state"), "state", data, log_ns, wall_ns, msg.seq)
        for frame in frames[1:]:
            self._add(frame.topic, "swarm", frame.message, log_ns, wall_ns, derived=_DERIVED)
        if self.inputs is not None:
            self.inputs.state(agent, msg.seq, msg.t, list(msg.x_hat))

    def plan(self, agent: str, data: Mapping[str, object], wall_ns: int) -> None:
        self._add(agent_topic(agent, "plan"), "plan", data, self.now, wall_ns)

    def grant(self, to: str, msg: Grant, wall_ns: int) -> None:
        log_ns = self.now if self.realtime else sim_ns(msg.t, self.t_end)  # a real-time kill has t = 0
        data = as_dict(msg)
        data["to"] = to
        self._add(GRANTS, "clock", data, log_ns, wall_ns)

    def control(self, msg: Control, wall_ns: int) -> None:
        log_ns = 0 if msg.kind == "start" else sim_ns(msg.t_end, self.t_end)
        self._add(CONTROL, "control", as_dict(msg), log_ns, wall_ns)

    def summary(self, agent: str, msg: SummaryMsg, wall_ns: int) -> None:
        end = msg.crashed if msg.crashed is not None else self.t_end
        log_ns = sim_ns(end, self.t_end)
        self._add(agent_topic(agent, "summary"), "summary", msg.model_dump(), log_ns, wall_ns)
        if self.view is not None:
            for frame in self.view.on_summary(agent, msg):
                self._add(frame.topic, "timing", frame.message, sim_ns(frame.t, self.t_end), wall_ns,
                          derived=_DERIVED)  # fmt: skip
        if self.inputs is not None:
            self.inputs.summary(agent, msg)
        crashed = f"crashed at t = {msg.crashed:g}; " if msg.crashed is not None else ""
        counts = f"{msg.broadcasts} broadcasts, {msg.received} received, {msg.rejected} rejected"
        line = f"agent {agent}: {crashed}{counts}"
        self.log(WARNING if msg.rejected or msg.crashed is not None else INFO, line, end, f"agent/{agent}")

    def fault(self, record: FaultRecord, wall_ns: int) -> None:
        """A fault record taken: ``record`` is the FaultMsg's fields with its ``receiver``."""
        t = fault_time(record["kind"], record["t"], record["t_apply"])
        log_ns = sim_ns(t, self.t_end)
        self._add(FAULT_RECORDS, "fault", record, log_ns, wall_ns)
        if self.view is not None and str(record["receiver"]) in self.view.index:
            frame = self.view.count_fault(str(record["receiver"]), str(record["kind"]), t)
            self._add(frame.topic, "faults", frame.message, log_ns, wall_ns, derived=_DERIVED)
        if self.inputs is not None:
            self.inputs.fault(record)

    def rejected(self, where: KeyParts, key: str, why: str, payload: bytes, wall_ns: int) -> None:
        """A refused message, on its topic's ``/rejected`` channel (and the first ones on /log)."""
        data = {"error": why, "size": len(payload), "head_hex": payload[:32].hex(), "key": key}
        self._add(rejected_topic(where), "rejected", data, self.now, wall_ns)
        self.refusals += 1
        if self.refusals <= MAX_LOGGED_REFUSALS:
            self.log(WARNING, f"refused a message on {key}: {why}")
        elif not self.stopped_logging:
            self.stopped_logging = True
            self.log(WARNING, f"more than {MAX_LOGGED_REFUSALS} refusals: the rest are only on the "
                              "<topic>/rejected channels")  # fmt: skip

    # -- the end ---------------------------------------------------------------------------
    def verified(self, verification: Verdict, unlike: list[str]) -> None:
        """The verification's line (and the fault records unlike their summaries), at the horizon."""
        v = verification
        counts = f"{v['recorded_broadcasts']} broadcasts recorded, {v['sent_broadcasts']} sent by the agents"
        if v["ok"]:
            self.log(INFO, f"verified: {counts}; {v.get('rejected')} messages refused", self.t_end)
        else:
            self.log(ERROR, f"MISMATCH: {counts}: {v.get('disagreement')}", self.t_end)
        if not v.get("complete"):
            self.log(WARNING, "not every agent's summary came: the verification is incomplete", self.t_end)
        for line in unlike:
            self.log(WARNING, f"fault records unlike the summary: {line}", self.t_end)

    def derive(self, max_silence: float | None) -> None:
        """The x(t) channels (:mod:`etswarm.recorder.derived`) and their /log line."""
        if self.inputs is None:
            return
        result = self.inputs.derive(self.t_end, max_silence)
        wall = time.time_ns()
        for agent, t, msg in result.records:
            self._add(agent_topic(agent, "x"), "x", msg, sim_ns(t, self.t_end), wall, derived=_REPLAYED)
        self.log(INFO if result.ok else WARNING, result.line, self.t_end)


def topology_of(run: dict[str, JSONValue]) -> tuple[Topology | None, str]:
    """The run's topology, for the derived channels (None and why, if it does not load)."""
    from etswarm.topology.load import topology_from_document

    document = run.get("topology")
    if not isinstance(document, dict):
        return None, "no topology document"
    try:
        return topology_from_document(document, "the run's topology"), ""
    except (ValueError, TypeError, KeyError) as exc:  # TopologyError is a ValueError
        return None, str(exc).splitlines()[0][:300] if str(exc) else exc.__class__.__name__


def fault_data(agent: str, msg: FaultMsg) -> FaultRecord:
    """A fault record as the recording has it: the receiver (the key's agent) and the FaultMsg."""
    return cast(FaultRecord, {"receiver": agent, **msg.model_dump()})
