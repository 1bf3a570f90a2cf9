"""The recording as an MCAP file: one channel per key, JSON messages with JSON schemas.

log time = receive time, publish time = the sender's wall time, sequence = seq (broadcasts).
The run description (topology document, x0, horizon, clock) is stored as metadata, so a
recording is self-contained; the recorder's verification is stored as metadata at the end.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer
from pydantic import ValidationError

from bus.data import JSONObject
from bus.messages import ControlMsg, FaultMsg, GrantMsg, PlanMsg, StateMsg, SummaryMsg

SCHEMAS: JSONObject = {
    "state": StateMsg,
    "plan": PlanMsg,
    "clock": GrantMsg,
    "control": ControlMsg,
    "summary": SummaryMsg,
    "fault": FaultMsg,  # with the receiver added from the key (the faults channel)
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
            schema: JSONObject = model.model_json_schema() if model is not None else REJECTED_SCHEMA
            if kind == "fault":
                schema["properties"]["receiver"] = {"type": "string"}
            name = f"etswarm.{model.__name__ if model is not None else 'Rejected'}"
            self._schemas[kind] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schemas[kind]

    def add(
        self, topic: str, kind: str, data: JSONObject, log_ns: int, publish_ns: int, seq: int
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

    run: JSONObject
    verification: JSONObject | None
    topic_counts: Counter[str]
    states: list[tuple[str, JSONObject]]  # (agent, message) in file order
    control_messages: int
    rejected: int
    first_ns: int | None
    last_ns: int | None
    summaries: dict[str, JSONObject] = field(default_factory=dict)
    truncated: bool = False  # the file ends without a footer (the recorder crashed)
    faults: list[JSONObject] = field(default_factory=list)  # the faults channel, in file order

    @property
    def broadcasts(self) -> Counter[str]:
        return Counter(agent for agent, _ in self.states)


class RecordingError(ValueError):
    """A file that is not an etswarm recording; the text says why, in one line."""


MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 256 * 2**20  # uncompressed; the recorder writes chunks of 64 KiB
# What the record parsers raise on bytes that are not a record of their kind (a complete record
# that is damaged, or not MCAP at all): short reads, bad UTF-8, failed CRCs, bad zstd frames.
_DAMAGED = (struct.error, McapError, ValueError, zstandard.ZstdError)


def read_recording(path: Path) -> Recording:
    """Read an etswarm MCAP file in one pass: complete, or cut short at any byte by a crash.

    A file cut short (or damaged) yields every message up to its last complete, intact record,
    with ``truncated`` set; ``run`` is empty when the file holds no run description (cut inside
    its first records). A file that does not start with the MCAP magic, or whose run description,
    verification or messages are not what the recorder writes, raises :class:`RecordingError`.
    """
    run: JSONObject | None = None
    verification: JSONObject | None = None
    counts: Counter[str] = Counter()
    states: list[tuple[str, JSONObject]] = []
    summaries: dict[str, JSONObject] = {}
    faults: list[JSONObject] = []
    control = rejected = 0
    first = last = None
    footer = False
    channels: dict[int, Channel] = {}
    for record in _records(path):
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            if record.name == RUN_METADATA:
                run = _run_description(_metadata(record))
            elif record.name == VERIFICATION_METADATA:
                verification = _verification(_metadata(record))
        elif isinstance(record, Footer):
            footer = True
        elif isinstance(record, Message) and record.channel_id in channels:
            channel = channels[record.channel_id]
            counts[channel.topic] += 1
            first = record.log_time if first is None else min(first, record.log_time)
            last = record.log_time if last is None else max(last, record.log_time)
            kind = channel.metadata.get("kind", "")
            if kind == "state":
                states.append((_agent_of(channel), _message(channel, record, StateMsg)))
            elif kind in ("plan", "clock", "control"):
                control += 1
            elif kind == "summary":
                summaries[_agent_of(channel)] = _message(channel, record, None)
            elif kind == "rejected":
                rejected += 1
            elif kind == "fault":
                faults.append(_message(channel, record, None))
    d = run["topology"].get("dimension") if run is not None else None
    for agent, m in states:  # the recorder's own acceptance rule: x_hat has d entries
        if isinstance(d, int) and len(m["x_hat"]) != d:
            n = f"{len(m['x_hat'])} entries, not {d}"
            raise RecordingError(f"not an etswarm recording (a state of agent {agent} has {n})")
    return Recording(
        run or {}, verification, counts, states, control, rejected, first, last, summaries, not footer, faults
    )


def _json(text: str | bytes, what: str) -> Any:
    try:
        return json.loads(text)
    except (ValueError, RecursionError):  # JSONDecodeError, bad UTF-8, 4300-digit ints; nesting
        raise RecordingError(f"not an etswarm recording ({what} is not JSON)") from None


def _metadata(record: Metadata) -> JSONObject:
    return {k: _json(v, f"{record.name} metadata '{k}'") for k, v in record.metadata.items()}


# The run description's fields and their types, as the coordinator serves it (launch.py).
_RUN_FIELDS: dict[str, tuple[type, ...]] = {
    "run_id": (str,),
    "clock": (str,),
    "topology": (dict,),
    "agents": (list,),
    "t_end": (int, float),
}


_KIND = {dict: "map", list: "list", str: "string", int: "number", float: "number", bool: "boolean"}


def _run_description(run: JSONObject) -> JSONObject:
    for key, types in _RUN_FIELDS.items():
        value = run.get(key)
        if key not in run:
            raise RecordingError(f"not an etswarm recording (run metadata '{key}' is missing)")
        if not isinstance(value, types) or isinstance(value, bool):
            got, want = _KIND.get(type(value), type(value).__name__), _KIND[types[0]]
            raise RecordingError(f"not an etswarm recording (run metadata '{key}' is a {got}, not a {want})")
    if not all(isinstance(a, str) for a in run["agents"]):
        raise RecordingError("not an etswarm recording (run metadata 'agents' is not a list of ids)")
    if not (math.isfinite(run["t_end"]) and run["t_end"] > 0):
        raise RecordingError("not an etswarm recording (run metadata 't_end' is not a positive number)")
    if "x0" in run and not isinstance(run["x0"], dict):
        raise RecordingError("not an etswarm recording (run metadata 'x0' is not a map)")
    return run


def _verification(data: JSONObject) -> JSONObject:
    ok = isinstance(data.get("ok"), bool)
    counts = all(isinstance(data.get(k), int) for k in ("recorded_broadcasts", "sent_broadcasts"))
    if not (ok and counts):
        raise RecordingError("not an etswarm recording (verification metadata without ok and counts)")
    return data


def _agent_of(channel: Channel) -> str:
    parts = channel.topic.split("/")
    if len(parts) != 5 or parts[2] != "agent":
        raise RecordingError(f"not an etswarm recording (topic {channel.topic!r} is not an agent's key)")
    return parts[3]


def _message(channel: Channel, record: Message, model: Any) -> JSONObject:
    data = _json(record.data, f"a message on {channel.topic}")
    if not isinstance(data, dict):
        raise RecordingError(f"not an etswarm recording (a message on {channel.topic} is not a map)")
    if model is not None:
        try:
            model.model_validate(data)
        except ValidationError:
            raise RecordingError(
                f"not an etswarm recording (a message on {channel.topic} is not a {model.__name__})"
            ) from None
    return data


class _ExactStream(ReadDataStream):
    """A record's bytes, read strictly: a read past its end is damage, not a short string."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


def _records(path: Path) -> Iterator[McapRecord]:
    """Every complete record in file order (chunks opened), stopping quietly where a crash cut
    the file or a record is damaged: a recording cut short keeps every message up to its last
    complete record. Memory is bounded by the largest record, and no record is read past the
    end of the file."""
    with path.open("rb") as f:
        magic = f.read(len(MAGIC))
        if magic != MAGIC:
            raise RecordingError("not an MCAP file (it does not start with the MCAP magic)")
        remaining = path.stat().st_size - len(MAGIC)
        while True:
            head = f.read(9)
            if len(head) < 9:
                return
            opcode, length = struct.unpack("<BQ", head)
            remaining -= 9
            if length > remaining:  # the file ends inside this record
                return
            body = f.read(length)
            if len(body) < length:
                return
            remaining -= length
            try:
                records = _parse(opcode, body)
            except _DAMAGED:
                return
            yield from records
            if opcode == Opcode.FOOTER:
                return


def _parse(opcode: int, body: bytes) -> list[McapRecord]:
    """The records of one complete record: itself, or the records inside a chunk."""
    stream = _ExactStream(io.BytesIO(body))
    if opcode == Opcode.HEADER:
        return [Header.read(stream)]
    if opcode == Opcode.FOOTER:
        return [Footer.read(stream)]
    if opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if opcode == Opcode.METADATA:
        return [Metadata.read(stream)]
    if opcode == Opcode.CHUNK:
        return _chunk_records(Chunk.read(stream))
    return []  # indexes, statistics, attachments, data end: nothing this reader needs


def _chunk_records(chunk: Chunk) -> list[McapRecord]:
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise McapError(f"chunk of {chunk.uncompressed_size} bytes")
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise McapError(f"unsupported compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size or (
        chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc
    ):
        raise McapError("chunk fails its size or CRC check")
    records: list[McapRecord] = []
    stream = _ExactStream(io.BytesIO(data))
    while stream.count < len(data):
        opcode, length = stream.read1(), stream.read8()
        body = stream.read(length)
        records.extend(_parse(opcode, body) if opcode != Opcode.CHUNK else [])
    return records
