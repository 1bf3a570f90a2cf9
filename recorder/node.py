"""The recorder shell: subscribes to the whole run and writes it to MCAP as it happens.

Rules:

1. Fetch the run description from ``run`` (retrying until a timeout), open the file, write
   the description as metadata, subscribe to ``etswarm/<run>/**``, declare
   ``alive/recorder/<run>``.
2. Every message is written on its key's stable topic, at its sim time (:mod:`etswarm.recorder.timeline`,
   :mod:`etswarm.recorder.topics`). A message refused is written to ``<topic>/rejected`` with the reason
   and counted, never as a broadcast: one that fails its schema (a ``wall`` outside [0, 1e10] s,
   so every MCAP time fits its 64 bits), a state a receiver would refuse
   (:func:`etswarm.agents.acceptance.refuse_wire_state`: the next seq, within the horizon and not
   before the sender's last),
   a summary the coordinator would refuse (:func:`etswarm.agents.acceptance.refuse_summary`: before the
   stop, a second one, the wrong dimension), a fault record beyond what its receiver can claim
   (:class:`etswarm.recorder.verify.FaultClaims`), an agent's log line past MAX_LOG_LINES + 1. Fault
   records go on one ``/fault_records`` channel, each with the receiver named; one naming a
   broadcast not recorded yet is held until it is (bounded), and refused if it never is. An
   agent's log lines (``agent/<id>/log``) go on ``/log``, named ``agent/<id>``.
3. The file is flushed at least every ``flush_interval`` seconds: a crash loses at most the
   messages held for the chunk in progress (:mod:`etswarm.recorder.mcap_writer`).
4. After ``control`` stop, once every agent's summary is in (or ``finish_timeout`` passed),
   verify per agent that the recorded broadcasts equal its sent count with seqs 1..N, write
   the verification as metadata and publish it on ``recorder/report``; then go on recording
   until ``control`` done (bounded), so that the file holds every message of the run and
   closing the session cannot lose the report. Then write the derived x(t) channels
   (:mod:`etswarm.recorder.derived`, bounded) and close the file.
5. If the coordinator's token vanishes before ``done`` (its process was killed), close the
   file with what it holds and fail naming the cause: the recorder never waits forever.
6. A write that fails (a full disk) ends the recording with the cause and the file named, in
   the recorder's own error and in a report carrying ``error``, so the run fails saying so.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from etswarm.agents.acceptance import come, refuse_summary, refuse_wire_state
from etswarm.bus.data import JSONValue
from etswarm.bus.keys import KeyParts, RunKeys
from etswarm.bus.messages import (
    BadMessage,
    FaultMsg,
    LogMsg,
    ReportMsg,
    SummaryMsg,
    decode_obj,
    encode,
)
from etswarm.bus.transport import Bus, ask
from etswarm.bus.wire import MAX_LOG_LINES, Answer, Control, Grant, State, as_dict
from etswarm.recorder.decoding import DECODERS
from etswarm.recorder.mcap_writer import (
    RECORDING_FORMAT,
    RECORDING_METADATA,
    RUN_METADATA,
    VERIFICATION_METADATA,
    RecordingWriter,
    metadata_text,
)
from etswarm.recorder.records import FaultRecord, Verdict
from etswarm.recorder.schemas import ERROR
from etswarm.recorder.timeline import Timeline, fault_data, topology_of
from etswarm.recorder.verify import FAULT_NOTE, FaultClaims, crashes_of, neighbours_of, verify_counts

MAX_NS = 2**64 - 1  # MCAP's times are unsigned 64-bit nanoseconds
MAX_HELD = 16  # fault records held per (receiver, sender) until the broadcast they name is recorded
# The recording's word on its fault records: how many, how many refused, and what they are.
FAULTS_METADATA = "etswarm.faults"


REPORT_GRACE_S = 2.0  # how long a failing recorder waits for the coordinator to hear its report

class RecorderSetupError(Exception):
    """The recorder cannot start (no coordinator answered, unwritable file)."""


class RecorderFailed(Exception):
    """The recording broke off (the coordinator vanished, the disk is full); the text says why."""


def fetch_run(bus: Bus, keys: RunKeys, timeout: float) -> dict[str, JSONValue]:
    """The run description from the coordinator's ``run`` queryable, retrying until ``timeout``."""
    reply = ask(bus, keys.run, timeout)
    if reply is None:
        raise RecorderSetupError(f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s")
    try:
        data = decode_obj(reply[1]) if reply[0] else None
    except BadMessage:
        data = None
    t_end = data.get("t_end") if isinstance(data, dict) else None
    horizon = isinstance(t_end, int | float) and not isinstance(t_end, bool) and 0 < t_end < math.inf
    if not isinstance(data, dict) or not isinstance(data.get("agents"), list) or not horizon:
        raise RecorderSetupError(f"bad run description from the coordinator of run '{keys.run_id}'")
    return data


class RecorderNode:
    """Records one run (rules at the top of this module)."""

    def __init__(
        self,
        bus: Bus,
        run_id: str,
        out: Path,
        *,
        run_timeout: float = 10.0,
        finish_timeout: float = 10.0,
        flush_interval: float = 0.5,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.keys = RunKeys(run_id)
        self.out = out
        self.run_timeout = run_timeout
        self.finish_timeout = finish_timeout
        self.flush_interval = flush_interval
        self.wall = wall_clock
        self.poll_interval = 0.005
        self._done = False
        self._coordinator_seen = self._coordinator_lost = False
        self.rejected = 0
        self.faults = 0  # fault records written, and refused
        self.faults_refused = 0

    def run(self) -> Verdict:
        keys = self.keys
        run = self.run_doc = fetch_run(self.bus, keys, self.run_timeout)
        agents = [str(a) for a in run["agents"]]  # type: ignore[union-attr]  # a list: fetch_run checked it
        document = run.get("topology")
        dimension = document.get("dimension") if isinstance(document, dict) else None
        self.dimension = dimension if isinstance(dimension, int) and dimension > 0 else None
        self.t_end = float(run["t_end"])  # type: ignore[arg-type]  # a number: fetch_run checked it
        self.realtime = run.get("clock") == "realtime"
        self.crashes = crashes_of(run.get("faults"))
        self.claims = FaultClaims(neighbours_of(agents, run.get("topology")), self.crashes, self.t_end)
        self._last: dict[str, tuple[int, float]] = {}
        self._held: dict[str, list[tuple[int, FaultRecord, int]]] = {}  # by sender: (seq, record, received)
        self._holding: dict[tuple[str, str], int] = {}  # held per (receiver, sender)
        self._stopped = False
        self._t0: float | None = None
        self._speed = 1.0
        self._crash_granted: set[str] = set()
        self._fault_counts: Counter[tuple[str, str, str]] = Counter()  # (receiver, sender, kind)
        self._links: dict[str, dict[str, dict[str, int]]] = {}  # each taken summary's links
        self._log_lines: Counter[str] = Counter()  # agent/<id>/log lines taken, per agent
        try:
            writer = RecordingWriter(self.out)
        except OSError as exc:
            raise RecorderSetupError(f"cannot write {self.out}: {exc.strerror}") from None
        try:
            writer.metadata(RUN_METADATA, {k: metadata_text(v) for k, v in run.items()})
            writer.metadata(RECORDING_METADATA, RECORDING_FORMAT)
            self.timeline = Timeline(writer, run, *topology_of(run))
            return self._record_run(writer, agents)
        except OSError as exc:  # ENOSPC, EIO: say which, and which file
            why = f"cannot write {self.out}: {exc.strerror or exc}"
            self._report_error(why)
            raise RecorderFailed(why) from None
        finally:
            with contextlib.suppress(OSError):  # already reported: the first failed write says why
                writer.close()

    def _report_error(self, why: str) -> None:
        msg = ReportMsg(ok=False, recorded_broadcasts=0, sent_broadcasts=0, agents={}, rejected=self.rejected,
                        complete=False, recording=str(self.out), error=why)  # fmt: skip
        self.bus.publish(self.keys.recorder_report, encode(msg))
        # Stay until the coordinator has acted on it (it ends the run and leaves), at most
        # REPORT_GRACE_S: closing the session at once could lose the report, and the run would
        # fail with "the recorder left" instead of the real cause.
        deadline = time.monotonic() + REPORT_GRACE_S
        while not self._coordinator_lost and time.monotonic() < deadline:
            time.sleep(0.02)

    def _on_coordinator(self, key: str, alive: bool) -> None:
        if alive:
            self._coordinator_seen = True
        elif self._coordinator_seen:
            self._coordinator_lost = True

    def _record_run(self, writer: RecordingWriter, agents: list[str]) -> Verdict:
        keys = self.keys
        drain = self.bus.subscribe_drain(keys.everything)
        self.bus.watch_tokens(keys.alive("coordinator", "*"), self._on_coordinator)
        self.bus.declare_token(keys.alive("recorder", keys.run_id))
        seqs: dict[str, list[int]] = {a: [] for a in agents}
        sent: dict[str, int] = {}
        stopped_at: float | None = None
        last_flush = time.monotonic()
        while True:
            waited = time.monotonic() - (stopped_at or 0.0)
            if stopped_at is not None and (len(sent) == len(agents) or waited > self.finish_timeout):
                break
            if self._coordinator_lost:
                why = f"the coordinator of run '{keys.run_id}' left before the run was done"
                self.timeline.log(ERROR, why)
                writer.flush()
                raise RecorderFailed(f"{why}; {self.out} holds what was recorded")
            # Work in batches: whatever arrived since the last look. Off the critical path,
            # a short sleep when idle costs less than a wake-up per message.
            batch = drain()
            if not batch:
                time.sleep(self.poll_interval)
            for key, payload, receive_ns in batch:
                control = self._record(key, payload, receive_ns, seqs, sent)
                if control == "stop" and stopped_at is None:
                    stopped_at = time.monotonic()
            if time.monotonic() - last_flush >= self.flush_interval:
                writer.flush(full=False)  # the newest sim time stays: a late message still fits
                last_flush = time.monotonic()
        self._refuse_held()
        verification = verify_counts(agents, seqs, sent)
        verification["rejected"] = self.rejected
        verification["complete"] = len(sent) == len(agents)
        stored = {k: v for k, v in verification.items() if k != "disagreement"}
        writer.metadata(VERIFICATION_METADATA, {k: metadata_text(v) for k, v in stored.items()})
        unlike = self._unlike_summaries(sent)
        claims = {"recorded": self.faults, "refused": self.faults_refused, "note": FAULT_NOTE,
                  "unlike_summaries": unlike}  # fmt: skip
        writer.metadata(FAULTS_METADATA, {k: metadata_text(v) for k, v in claims.items()})
        self.timeline.verified(verification, unlike)
        writer.flush()
        verification["recording"] = str(self.out)
        self.bus.publish(keys.recorder_report, encode(ReportMsg.model_validate(verification)))
        # Keep recording until ``done``: it is a message of the run like any other.
        deadline = time.monotonic() + self.finish_timeout
        while not self._done and not self._coordinator_lost and time.monotonic() < deadline:
            for key, payload, receive_ns in drain():
                self._record(key, payload, receive_ns, seqs, sent)
            time.sleep(self.poll_interval)
        self._refuse_held()
        silence = self.run_doc.get("max_silence")
        self.timeline.derive(float(silence) if isinstance(silence, int | float) else None)
        return verification

    def _check_state(self, agent: str, msg: State) -> None:
        """The receivers' acceptance rule, so that only real broadcasts are counted."""
        last_seq, last_t = self._last.get(agent, (0, 0.0))
        why = refuse_wire_state(msg.seq, msg.x_hat, dimension=self.dimension, last_seq=last_seq, t=msg.t,
                                not_before=last_t, t_end=self.t_end)  # fmt: skip
        if why is not None:
            raise BadMessage(why)
        self._last[agent] = (msg.seq, msg.t)

    def _come(self, t: float) -> bool:
        return come(t, t0=self._t0, speed=self._speed, wall=self.wall())

    def _check_summary(self, agent: str, msg: SummaryMsg, sent: dict[str, int]) -> None:
        """The coordinator's rule for a summary (the same function), so both take the same one."""
        if agent not in self.claims.neighbours:
            raise BadMessage(f"a summary of '{agent}', not an agent of the run")
        crash_at = self.crashes.get(agent)
        if crash_at is None:
            due = False
        else:
            due = self._come(crash_at) if self.realtime else agent in self._crash_granted
        why = refuse_summary(
            msg, dimension=self.dimension, t_end=self.t_end, taken=agent in sent, crash_at=crash_at,
            stopped=self._stopped or (self.realtime and self._come(self.t_end)), crash_due=due,
        )  # fmt: skip
        if why is not None:
            raise BadMessage(why)

    def _check_fault(self, agent: str, msg: FaultMsg) -> bool:
        """Bound what a receiver claims (:class:`FaultClaims`); True if the broadcast the record
        names is not recorded yet (then the record is held)."""
        why = self.claims.refuse(agent, msg.kind, msg.sender, msg.seq, msg.t, msg.t_apply)
        ahead = msg.sender is not None and msg.seq > self._last.get(msg.sender, (0, 0.0))[0]
        if why is None and ahead and self._holding.get((agent, msg.sender or ""), 0) >= MAX_HELD:
            why = f"{msg.kind} record of {msg.sender}/{msg.seq}, a broadcast not recorded"
        if why is not None:
            raise BadMessage(why)
        self.claims.take(agent, msg.kind, msg.sender, msg.seq)
        return ahead

    def _check_log(self, agent: str) -> None:
        """An agent's log line: of an agent of the run, and within what an agent sends
        (etswarm.agents.log)."""
        if agent not in self.claims.neighbours:
            raise BadMessage(f"a log line of '{agent}', not an agent of the run")
        if self._log_lines[agent] > MAX_LOG_LINES:
            raise BadMessage(f"more than {MAX_LOG_LINES + 1} log lines from agent {agent}")
        self._log_lines[agent] += 1

    def _unlike_summaries(self, sent: dict[str, int]) -> list[str]:
        """Links whose fault records disagree with the link counts in the receiver's own summary
        (both are the receiver's claims; the first 20)."""
        out: list[str] = []
        for receiver in [a for a in self.claims.neighbours if a in sent]:
            links = self._links.get(receiver, {})
            for sender in sorted(self.claims.neighbours[receiver]):
                for kind, name in (("drop", "dropped"), ("delay", "delayed"), ("stale", "stale")):
                    records = self._fault_counts[(receiver, sender, kind)]
                    claimed = links.get(sender, {}).get(name, 0)
                    if records != claimed and len(out) < 20:
                        out.append(f"{sender} -> {receiver}: {records} {kind} records, its summary says "
                                   f"{claimed} {name}")  # fmt: skip
        return out

    def _release(self, sender: str, seq: int) -> None:
        """Write the held fault records that name ``sender``'s broadcasts up to ``seq``."""
        held = self._held[sender]
        for item in [h for h in held if h[0] <= seq]:
            held.remove(item)
            _, data, wall_ns = item
            self._holding[(str(data["receiver"]), sender)] -= 1
            self.timeline.fault(data, wall_ns)
            self.faults += 1
            self._fault_counts[(str(data["receiver"]), sender, str(data["kind"]))] += 1
        if not held:
            del self._held[sender]

    def _refuse_held(self) -> None:
        """Fault records whose broadcast never came are refused, as claims beyond the record."""
        for sender, held in self._held.items():
            for seq, data, wall_ns in held:
                self.rejected += 1
                self.faults_refused += 1
                why = f"{data['kind']} record of {sender}/{seq}, a broadcast not recorded"
                who = str(data["receiver"])
                self.timeline.rejected(KeyParts("fault", who), f"agent/{who}/fault", why, b"", wall_ns)
        self._held.clear()
        self._holding.clear()

    def _record(
        self, key: str, payload: bytes, receive_ns: int, seqs: dict[str, list[int]], sent: dict[str, int]
    ) -> str | None:
        """Write one message; the kind of a control message (start, stop, done), else None."""
        where = self.keys.parse(key)
        kind = where.kind if where is not None else ""
        decoder = DECODERS.get(kind)
        if where is None or decoder is None:
            return None  # config/run queries, liveliness, the recorder's own report
        agent = where.agent or ""
        held = False
        try:
            if not 0 <= receive_ns <= MAX_NS:  # the router's stamp: refused, never clamped
                receive_ns = time.time_ns()
                raise BadMessage("a receive time outside MCAP's 64-bit nanoseconds")
            msg = decoder(payload)
            if isinstance(msg, State):
                self._check_state(agent, msg)
            elif isinstance(msg, SummaryMsg):
                self._check_summary(agent, msg, sent)
            elif isinstance(msg, FaultMsg):
                held = self._check_fault(agent, msg)
            elif isinstance(msg, LogMsg):
                self._check_log(agent)
        except BadMessage as exc:
            self.rejected += 1
            self.faults_refused += kind == "fault"
            self.timeline.rejected(where, key[len(self.keys.root) + 1 :], str(exc), payload, receive_ns)
            return None
        timeline = self.timeline
        if isinstance(msg, State):
            if agent in seqs:
                seqs[agent].append(msg.seq)
            timeline.state(agent, msg, receive_ns, self.rejected)
            if self._held and agent in self._held:
                self._release(agent, msg.seq)
        elif isinstance(msg, SummaryMsg):
            sent[agent] = msg.broadcasts
            self._links[agent] = msg.links
            timeline.summary(agent, msg, receive_ns)
        elif isinstance(msg, FaultMsg):
            data = fault_data(agent, msg)
            if held:
                sender = msg.sender or ""
                self._held.setdefault(sender, []).append((msg.seq, data, receive_ns))
                self._holding[(agent, sender)] = self._holding.get((agent, sender), 0) + 1
                return None
            self.faults += 1
            self._fault_counts[(agent, msg.sender or "", msg.kind)] += 1
            timeline.fault(data, receive_ns)
        elif isinstance(msg, Grant):
            if msg.kind == "crash" and msg.agent == agent:
                self._crash_granted.add(agent)
            timeline.grant(agent, msg, receive_ns)
        elif isinstance(msg, Answer):
            timeline.plan(agent, as_dict(msg), receive_ns)
        elif isinstance(msg, LogMsg):
            timeline.agent_log(agent, msg, receive_ns)
        if not isinstance(msg, Control):
            return None
        timeline.control(msg, receive_ns)
        if msg.kind == "start" and self._t0 is None:
            self._t0, self._speed = msg.t0, msg.speed
        self._stopped = self._stopped or msg.kind == "stop"
        self._done = self._done or msg.kind == "done"
        return str(msg.kind)
