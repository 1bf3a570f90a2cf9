"""The recording as an MCAP file, read back (the writer is :mod:`etswarm.recorder.mcap_writer`).

Topics are stable (:mod:`etswarm.recorder.topics`), log time = sim time, publish time = the recorder's
receive time, sequence = seq (broadcasts). The run description (topology document, x0, horizon,
clock) is stored as metadata, so a recording is self-contained; the recorder's verification is
stored as metadata at the end. Recordings made before the stable topics (run id in every topic,
log time = receive time) are read too: ``conventions`` is then None.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, cast

from mcap.records import Channel, Footer, Metadata, Schema

from etswarm.bus.messages import SummaryMsg
from etswarm.recorder.mcap_checks import (
    RUN_STRINGS,
    RecordingError,
    RecordingTooLarge,
    agent_of,
    fault_record,
    message,
    metadata_values,
    run_description,
    state_message,
    verification_of,
)
from etswarm.recorder.mcap_records import ChunkInfo, Msg, RecordingFormatError, records
from etswarm.recorder.mcap_records import RecordingTooLarge as _TooLarge
from etswarm.recorder.mcap_writer import (
    RECORDING_FORMAT,
    RECORDING_METADATA,
    RUN_METADATA,
    VERIFICATION_METADATA,
    RecordingWriter,
    metadata_text,
)
from etswarm.recorder.records import FaultRecord, RunDocument, StateRecord, SummaryRecord, Verdict
from etswarm.recorder.schemas import DERIVED_KINDS

__all__ = [
    "RECORDING_FORMAT", "RECORDING_METADATA", "RUN_METADATA", "VERIFICATION_METADATA", "ChannelInfo",
    "Recording", "RecordingError", "RecordingTooLarge", "RecordingWriter", "metadata_text", "read_recording",
]  # fmt: skip


class ChannelInfo(NamedTuple):
    """What ``mcap info`` shows of a channel, and its ``kind``."""

    kind: str
    schema: str
    schema_encoding: str
    message_encoding: str


@dataclass
class Recording:
    """A recording read back: its run description, messages and verification, and what
    ``mcap info`` shows of the file."""

    run: RunDocument
    verification: Verdict | None
    topic_counts: Counter[str]
    states: list[tuple[str, StateRecord]]  # (agent, message) in file order
    control_messages: int
    rejected: int
    first_ns: int | None  # the first and last log time
    last_ns: int | None
    summaries: dict[str, SummaryRecord] = field(default_factory=dict)
    truncated: bool = False  # the file ends without a footer (the recorder crashed)
    faults: list[FaultRecord] = field(default_factory=list)  # the fault records, in file order
    file_bytes: int = 0
    channels: dict[str, ChannelInfo] = field(default_factory=dict)  # by topic
    chunks: dict[str, list[int]] = field(default_factory=dict)  # compression: [chunks, compressed, size]
    first_publish_ns: int | None = None
    last_publish_ns: int | None = None
    conventions: dict[str, str] | None = None  # the etswarm.recording metadata (None: an older file)
    log_levels: Counter[int] = field(default_factory=Counter)  # /log lines per foxglove.LogLevel

    @property
    def broadcasts(self) -> Counter[str]:
        return Counter(agent for agent, _ in self.states)


_WRITTEN = DERIVED_KINDS | {"log"}  # messages the recorder made: their publish time is when


class _Reading:
    """What one pass over the records gathers."""

    def __init__(self) -> None:
        self.rec = Recording(cast(RunDocument, {}), None, Counter(), [], 0, 0, None, None, truncated=True)
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, tuple[str, str]] = {}
        self.agents: dict[int, str] = {}
        self.run: RunDocument | None = None

    def message(self, record: Msg) -> None:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            return
        rec = self.rec
        rec.topic_counts[channel.topic] += 1
        rec.first_ns = record.log_time if rec.first_ns is None else min(rec.first_ns, record.log_time)
        rec.last_ns = record.log_time if rec.last_ns is None else max(rec.last_ns, record.log_time)
        kind = channel.metadata.get("kind", "")
        if kind not in _WRITTEN:  # the span of receive times: what came off the wire
            wall = record.publish_time
            rec.first_publish_ns = wall if rec.first_publish_ns is None else min(rec.first_publish_ns, wall)
            rec.last_publish_ns = wall if rec.last_publish_ns is None else max(rec.last_publish_ns, wall)
        if kind == "state":  # the agent's id once per channel, not once per message
            agent = self.agents.get(record.channel_id)
            if agent is None:
                agent = self.agents[record.channel_id] = agent_of(channel)
            rec.states.append((agent, state_message(channel, record)))
        elif kind in ("plan", "clock", "control"):
            rec.control_messages += 1
        elif kind == "summary":  # the first one counts, as for the recorder
            summary = cast(SummaryRecord, message(channel, record, SummaryMsg))
            rec.summaries.setdefault(agent_of(channel), summary)
        elif kind == "rejected":
            rec.rejected += 1
        elif kind == "fault":
            rec.faults.append(fault_record(channel, record))
        elif kind == "log":
            rec.log_levels[_log_level(record.data)] += 1

    def channel(self, record: Channel) -> None:
        self.channels[record.id] = record
        self.agents.pop(record.id, None)
        name, encoding = self.schemas.get(record.schema_id, ("", ""))
        kind = record.metadata.get("kind", "")
        self.rec.channels[record.topic] = ChannelInfo(kind, name, encoding, record.message_encoding)

    def metadata(self, record: Metadata) -> None:
        if record.name == RUN_METADATA:
            self.run = run_description(metadata_values(record, RUN_STRINGS))
        elif record.name == VERIFICATION_METADATA:
            self.rec.verification = verification_of(metadata_values(record))
        elif record.name == RECORDING_METADATA:
            self.rec.conventions = dict(record.metadata)

    def chunk(self, info: ChunkInfo) -> None:
        row = self.rec.chunks.setdefault(info.compression or "none", [0, 0, 0])
        row[0] += 1
        row[1] += info.compressed_size
        row[2] += info.uncompressed_size


def _log_level(data: bytes) -> int:
    """A foxglove.Log message's level (0, unknown, for one that does not say)."""
    try:
        level = json.loads(data).get("level")
    except (ValueError, AttributeError, RecursionError):
        return 0
    return level if isinstance(level, int) and not isinstance(level, bool) and 0 <= level <= 5 else 0


def read_recording(path: Path) -> Recording:
    """Read an etswarm MCAP file in one bounded pass: complete, or cut short at any byte.

    A file cut short (or damaged) yields every message up to its last complete, intact record,
    with ``truncated`` set; ``run`` is empty when the file holds no run description (cut inside
    its first records). A file that does not start with the MCAP magic, or whose run description,
    verification or messages are not what the recorder writes (states, summaries and fault
    records are validated with the wire's models), raises :class:`RecordingError`; a file over a
    reading limit (:mod:`etswarm.recorder.mcap_records`) raises :class:`RecordingTooLarge`.
    """
    reading = _Reading()
    rec = reading.rec
    try:
        for record in records(path):
            if isinstance(record, Msg):
                reading.message(record)
            elif isinstance(record, Channel):
                reading.channel(record)
            elif isinstance(record, Schema):
                reading.schemas[record.id] = (record.name, record.encoding)
            elif isinstance(record, Metadata):
                reading.metadata(record)
            elif isinstance(record, ChunkInfo):
                reading.chunk(record)
            elif isinstance(record, Footer):
                rec.truncated = False
    except RecordingFormatError as exc:
        raise RecordingError(str(exc)) from None
    except _TooLarge as exc:
        raise RecordingTooLarge(str(exc)) from None
    rec.file_bytes = path.stat().st_size
    run = reading.run
    d = run["topology"].get("dimension") if run is not None else None
    for agent, m in rec.states:  # the recorder's own acceptance rule: x_hat has d entries
        if isinstance(d, int) and len(m["x_hat"]) != d:
            n = f"{len(m['x_hat'])} entries, not {d}"
            raise RecordingError(f"not an etswarm recording (a state of agent {agent} has {n})")
    rec.run = run if run is not None else cast(RunDocument, {})
    return rec
