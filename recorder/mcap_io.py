"""The recording as an MCAP file: one channel per key, JSON messages with JSON schemas.

log time = receive time, publish time = the sender's wall time, sequence = seq (broadcasts).
The run description (topology document, x0, horizon, clock) is stored as metadata, so a
recording is self-contained; the recorder's verification is stored as metadata at the end.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from bus.messages import ControlMsg, GrantMsg, PlanMsg, StateMsg, SummaryMsg

SCHEMAS: dict[str, Any] = {
    "state": StateMsg,
    "plan": PlanMsg,
    "clock": GrantMsg,
    "control": ControlMsg,
    "summary": SummaryMsg,
}
REJECTED_SCHEMA = {
    "type": "object",
    "properties": {"error": {"type": "string"}, "size": {"type": "integer"}, "head_hex": {"type": "string"}},
}
RUN_METADATA = "etswarm.run"
VERIFICATION_METADATA = "etswarm.verification"


class RecordingWriter:
    """Writes messages as they come; ``flush()`` closes the current chunk onto the disk."""

    def __init__(self, path: Path, chunk_size: int = 64 * 1024) -> None:
        self.path = path
        self._stream: IO[bytes] = path.open("wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="etswarm")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def _schema(self, kind: str) -> int:
        if kind not in self._schemas:
            model = SCHEMAS.get(kind)
            schema = model.model_json_schema() if model is not None else REJECTED_SCHEMA
            name = f"etswarm.{model.__name__ if model is not None else 'Rejected'}"
            self._schemas[kind] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schemas[kind]

    def add(
        self, topic: str, kind: str, data: dict[str, Any], log_ns: int, publish_ns: int, seq: int
    ) -> None:
        """One message on ``topic`` (kind: state, plan, clock, control, summary, rejected)."""
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema(kind), metadata={"kind": kind}
            )
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=log_ns,
            data=json.dumps(data).encode(),
            publish_time=publish_ns,
            sequence=seq,
        )

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name=name, data=data)

    def flush(self) -> None:
        self._writer.flush()  # type: ignore[no-untyped-call]

    def close(self) -> None:
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._stream.close()


@dataclass
class Recording:
    """A recording read back: its run description, messages and verification."""

    run: dict[str, Any]
    verification: dict[str, Any] | None
    topic_counts: Counter[str]
    states: list[tuple[str, dict[str, Any]]]  # (agent, message) in file order
    control_messages: int
    rejected: int
    first_ns: int | None
    last_ns: int | None
    summaries: dict[str, dict[str, Any]] = field(default_factory=dict)
    truncated: bool = False  # the file ends without a footer (the recorder crashed)

    @property
    def broadcasts(self) -> Counter[str]:
        return Counter(agent for agent, _ in self.states)


def read_recording(path: Path) -> Recording:
    """Read an etswarm MCAP file (complete, or cut short by a crash: no footer), in one pass."""
    run: dict[str, Any] = {}
    verification: dict[str, Any] | None = None
    counts: Counter[str] = Counter()
    states: list[tuple[str, dict[str, Any]]] = []
    summaries: dict[str, dict[str, Any]] = {}
    control = rejected = 0
    first = last = None
    footer = False
    channels: dict[int, Channel] = {}
    for record in _records(path):
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            data = {k: json.loads(v) for k, v in record.metadata.items()}
            if record.name == RUN_METADATA:
                run = data
            elif record.name == VERIFICATION_METADATA:
                verification = data
        elif isinstance(record, Footer):
            footer = True
        elif isinstance(record, Message) and record.channel_id in channels:
            channel = channels[record.channel_id]
            counts[channel.topic] += 1
            first = record.log_time if first is None else min(first, record.log_time)
            last = record.log_time if last is None else max(last, record.log_time)
            kind = channel.metadata.get("kind", "")
            parts = channel.topic.split("/")
            if kind == "state":
                states.append((parts[3], json.loads(record.data)))
            elif kind in ("plan", "clock", "control"):
                control += 1
            elif kind == "summary":
                summaries[parts[3]] = json.loads(record.data)
            elif kind == "rejected":
                rejected += 1
    return Recording(run, verification, counts, states, control, rejected, first, last, summaries, not footer)


def _records(path: Path) -> Iterator[Any]:
    """Every complete record in file order (chunks opened), stopping quietly where a crash cut
    the file: a recording cut short keeps every message up to its last complete record."""
    with path.open("rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            yield from reader.records
        except (EndOfFile, McapError):
            return
