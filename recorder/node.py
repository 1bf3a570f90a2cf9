"""The recorder shell: subscribes to the whole run and writes it to MCAP as it happens.

Rules:

1. Fetch the run description from ``run`` (retrying until a timeout), open the file, write
   the description as metadata, subscribe to ``etswarm/<run>/**``, declare
   ``alive/recorder/<run>``.
2. Every message is written on its key's channel. A message on a ``state`` key that a
   receiver would refuse (the acceptance rule of :mod:`agents.acceptance`, with sim time
   not before the sender's last) is written to ``<key>/rejected`` with the reason and
   counted, never as a broadcast. What the fault layers did (``agent/<id>/fault``) goes on
   one ``faults`` channel, each record with the receiver named.
3. The file is flushed at least every ``flush_interval`` seconds: a crash loses at most the
   chunk in progress.
4. After ``control`` stop, once every agent's summary is in (or ``finish_timeout`` passed),
   verify per agent that the recorded broadcasts equal its sent count with seqs 1..N, write
   the verification as metadata and publish it on ``recorder/report``; then go on recording
   until ``control`` done (bounded), so that the file holds every message of the run and
   closing the session cannot lose the report. Then close the file.
5. If the coordinator's token vanishes before ``done`` (its process was killed), close the
   file with what it holds and fail naming the cause: the recorder never waits forever.
6. A write that fails (a full disk) ends the recording with the cause and the file named, in
   the recorder's own error and in a report carrying ``error``, so the run fails saying so.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from pathlib import Path

from agents.acceptance import refuse_state
from bus.data import JSONObject
from bus.keys import RunKeys
from bus.messages import (
    BadMessage,
    ControlMsg,
    FaultMsg,
    GrantMsg,
    PlanMsg,
    ReportMsg,
    StateMsg,
    SummaryMsg,
    WireMessage,
    decode,
    decode_obj,
    encode,
)
from bus.transport import Bus, ask
from recorder.mcap_io import RUN_METADATA, VERIFICATION_METADATA, RecordingWriter
from recorder.verify import verify_counts

# The message model of each kind of key: agent/<id>/<kind>, and the run's own clock/control.
_MODELS: dict[str, type[WireMessage]] = {
    "plan": PlanMsg, "summary": SummaryMsg, "state": StateMsg, "fault": FaultMsg, "clock": GrantMsg,
    "control": ControlMsg,
}  # fmt: skip


class RecorderSetupError(RuntimeError):
    """The recorder cannot start (no coordinator answered, unwritable file)."""


class RecorderFailed(RuntimeError):
    """The recording broke off (the coordinator vanished, the disk is full); the text says why."""


def fetch_run(bus: Bus, keys: RunKeys, timeout: float) -> JSONObject:
    """The run description from the coordinator's ``run`` queryable, retrying until ``timeout``."""
    reply = ask(bus, keys.run, timeout)
    if reply is None:
        raise RecorderSetupError(f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s")
    try:
        data = decode_obj(reply[1]) if reply[0] else None
    except BadMessage:
        data = None
    if not isinstance(data, dict) or "agents" not in data:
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
        self.faults = 0

    def run(self) -> JSONObject:
        keys = self.keys
        run = fetch_run(self.bus, keys, self.run_timeout)
        agents = [str(a) for a in run["agents"]]
        self.dimension = int((run.get("topology") or {}).get("dimension", 0)) or None
        self._last: dict[str, tuple[int, float]] = {}
        try:
            writer = RecordingWriter(self.out)
        except OSError as exc:
            raise RecorderSetupError(f"cannot write {self.out}: {exc.strerror}") from None
        try:
            writer.metadata(RUN_METADATA, {k: json.dumps(v) for k, v in run.items()})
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

    def _on_coordinator(self, key: str, alive: bool) -> None:
        if alive:
            self._coordinator_seen = True
        elif self._coordinator_seen:
            self._coordinator_lost = True

    def _record_run(self, writer: RecordingWriter, agents: list[str]) -> JSONObject:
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
                writer.flush()
                raise RecorderFailed(
                    f"the coordinator of run '{keys.run_id}' left before the run was done; "
                    f"{self.out} holds what was recorded"
                )
            # Work in batches: whatever arrived since the last look. Off the critical path,
            # a short sleep when idle costs less than a wake-up per message.
            batch = drain()
            if not batch:
                time.sleep(self.poll_interval)
            for key, payload, log_ns in batch:
                control = self._record(writer, key, payload, log_ns, seqs, sent)
                if control == "stop" and stopped_at is None:
                    stopped_at = time.monotonic()
            if time.monotonic() - last_flush >= self.flush_interval:
                writer.flush()
                last_flush = time.monotonic()
        verification = verify_counts(agents, seqs, sent)
        verification["rejected"] = self.rejected
        verification["complete"] = len(sent) == len(agents)
        writer.metadata(VERIFICATION_METADATA, {k: json.dumps(v) for k, v in verification.items()})
        writer.flush()
        verification["recording"] = str(self.out)
        self.bus.publish(keys.recorder_report, encode(ReportMsg.model_validate(verification)))
        # Keep recording until ``done``: it is a message of the run like any other.
        deadline = time.monotonic() + self.finish_timeout
        while not self._done and not self._coordinator_lost and time.monotonic() < deadline:
            for key, payload, log_ns in drain():
                self._record(writer, key, payload, log_ns, seqs, sent)
            time.sleep(self.poll_interval)
        return verification

    def _check_state(self, agent: str, msg: StateMsg) -> None:
        """The receivers' acceptance rule, so that only real broadcasts are counted."""
        last_seq, last_t = self._last.get(agent, (0, 0.0))
        why = refuse_state(msg.seq, msg.x_hat, dimension=self.dimension, last_seq=last_seq, t=msg.t,
                           not_before=last_t)  # fmt: skip
        if why is not None:
            raise BadMessage(why)
        self._last[agent] = (msg.seq, msg.t)

    def _record(
        self,
        writer: RecordingWriter,
        key: str,
        payload: bytes,
        log_ns: int,
        seqs: dict[str, list[int]],
        sent: dict[str, int],
    ) -> str | None:
        """Write one message; the kind of a control message (start, stop, done), else None."""
        where = self.keys.parse(key)
        kind = where.kind if where is not None else ""
        model = _MODELS.get(kind)
        if where is None or model is None:
            return None  # config/run queries, liveliness, the recorder's own report
        agent = where.agent or ""
        try:
            msg = decode(model, payload)
            if isinstance(msg, StateMsg):
                self._check_state(agent, msg)
        except BadMessage as exc:
            self.rejected += 1
            writer.add(f"{key}/rejected", "rejected",
                       {"error": str(exc), "size": len(payload), "head_hex": payload[:32].hex()},
                       log_ns, log_ns, 0)  # fmt: skip
            return None
        data = msg.model_dump()
        wall_ns = int(data.get("wall", 0.0) * 1e9)
        seq = 0
        if isinstance(msg, StateMsg):
            seq = msg.seq
            if agent in seqs:
                seqs[agent].append(seq)
        elif isinstance(msg, SummaryMsg):
            sent[agent] = msg.broadcasts
        elif kind == "fault":
            key, data = self.keys.faults, {"receiver": agent, **data}
            self.faults += 1
        writer.add(key, kind, data, log_ns, wall_ns, seq)
        if not isinstance(msg, ControlMsg):
            return None
        self._done = self._done or msg.kind == "done"
        return str(msg.kind)
