"""The recording as an MCAP file: one channel per key, JSON messages with JSON schemas.

log time = receive time, publish time = the sender's wall time, sequence = seq (broadcasts).
The run description (topology document, x0, horizon, clock) is stored as metadata, so a
recording is self-contained; the recorder's verification is stored as metadata at the end.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.records import Channel, Footer, Metadata
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from bus.data import JSONObject
from bus.messages import MAX_ID, ControlMsg, FaultMsg, GrantMsg, PlanMsg, StateMsg, SummaryMsg
from recorder.mcap_records import Msg, RecordingFormatError, records
from recorder.mcap_records import RecordingTooLarge as _TooLarge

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
        # Never through a link: a symbolic link at the path is an error (ELOOP), not followed.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        self._stream: IO[bytes] = os.fdopen(fd, "wb")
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
    """A file that is not an etswarm recording, or over a reading limit; the text says why, in
    one line (:class:`RecordingTooLarge` names the limit and how to raise it)."""


class RecordingTooLarge(RecordingError):
    """A recording over a reading limit (``topology.limits``: ETSWARM_MAX_RECORDING_BYTES,
    ETSWARM_MAX_MESSAGES, or 256 MiB for one chunk)."""


def read_recording(path: Path) -> Recording:
    """Read an etswarm MCAP file in one bounded pass: complete, or cut short at any byte.

    A file cut short (or damaged) yields every message up to its last complete, intact record,
    with ``truncated`` set; ``run`` is empty when the file holds no run description (cut inside
    its first records). A file that does not start with the MCAP magic, or whose run description,
    verification or messages are not what the recorder writes (states, summaries and fault
    records are validated with the wire's models), raises :class:`RecordingError`; a file over a
    reading limit (:mod:`recorder.mcap_records`) raises :class:`RecordingTooLarge`.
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
    agents: dict[int, str] = {}
    try:
        for record in records(path):
            if isinstance(record, Msg):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                counts[channel.topic] += 1
                first = record.log_time if first is None else min(first, record.log_time)
                last = record.log_time if last is None else max(last, record.log_time)
                kind = channel.metadata.get("kind", "")
                if kind == "state":  # the agent's id once per channel, not once per message
                    agent = agents.get(record.channel_id)
                    if agent is None:
                        agent = agents[record.channel_id] = _agent_of(channel)
                    states.append((agent, _message(channel, record, StateMsg)))
                elif kind in ("plan", "clock", "control"):
                    control += 1
                elif kind == "summary":  # the first one counts, as for the recorder
                    summaries.setdefault(_agent_of(channel), _message(channel, record, SummaryMsg))
                elif kind == "rejected":
                    rejected += 1
                elif kind == "fault":
                    faults.append(_fault(channel, record))
            elif isinstance(record, Channel):
                channels[record.id] = record
                agents.pop(record.id, None)
            elif isinstance(record, Metadata):
                if record.name == RUN_METADATA:
                    run = _run_description(_metadata(record))
                elif record.name == VERIFICATION_METADATA:
                    verification = _verification(_metadata(record))
            elif isinstance(record, Footer):
                footer = True
    except RecordingFormatError as exc:
        raise RecordingError(str(exc)) from None
    except _TooLarge as exc:
        raise RecordingTooLarge(str(exc)) from None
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


def _bad(what: str) -> RecordingError:
    return RecordingError(f"not an etswarm recording ({what})")


def _run_description(run: JSONObject) -> JSONObject:
    for key, types in _RUN_FIELDS.items():
        value = run.get(key)
        if key not in run:
            raise _bad(f"run metadata '{key}' is missing")
        if not isinstance(value, types) or isinstance(value, bool):
            got, want = _KIND.get(type(value), type(value).__name__), _KIND[types[0]]
            raise _bad(f"run metadata '{key}' is a {got}, not a {want}")
    if not all(isinstance(a, str) for a in run["agents"]):
        raise _bad("run metadata 'agents' is not a list of ids")
    if not (math.isfinite(run["t_end"]) and run["t_end"] > 0):
        raise _bad("run metadata 't_end' is not a positive number")
    for key, kind in (("x0", "a map"), ("faults", "a map or null")):
        if key in run and not (isinstance(run[key], dict) or (key == "faults" and run[key] is None)):
            raise _bad(f"run metadata '{key}' is not {kind}")
    for key, may_be_null in (("speed", False), ("max_silence", True)):
        value = run.get(key)
        if key in run and not (may_be_null and value is None) and not _positive(value):
            raise _bad(f"run metadata '{key}' is not a positive number" + (" or null" if may_be_null else ""))
    if not isinstance(run.get("security", "off"), str):
        raise _bad("run metadata 'security' is not a string")
    return run


def _positive(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and 0 < value < math.inf


class _AgentVerdict(BaseModel):
    """One agent's row of the verification: the fields ``inspect`` checks (more may follow)."""

    model_config = ConfigDict(extra="allow", strict=True)
    recorded: int = Field(ge=0)
    sent: int | None = Field(ge=0)
    ok: bool


class _Verification(BaseModel):
    """The ``etswarm.verification`` metadata, as the recorder writes it (strict: "yes" is not
    True); fields beyond these are kept as they are."""

    model_config = ConfigDict(extra="allow", strict=True)
    ok: bool
    recorded_broadcasts: int = Field(ge=0)
    sent_broadcasts: int = Field(ge=0)
    agents: dict[str, _AgentVerdict] = {}
    rejected: int = Field(default=0, ge=0)
    complete: bool = True


def _verification(data: JSONObject) -> JSONObject:
    try:
        checked = _Verification.model_validate(data)
    except ValidationError as exc:
        raise _bad(f"verification metadata: {_first_error(exc)}") from None
    return {k: v for k, v in checked.model_dump().items() if k in data}


def _first_error(exc: ValidationError) -> str:
    """The first problem pydantic found, as ``field.path: what`` (one line, short)."""
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "the message"
    return " ".join(f"{where}: {err['msg']}"[:160].split())


def _agent_of(channel: Channel) -> str:
    parts = channel.topic.split("/")
    if len(parts) != 5 or parts[2] != "agent":
        raise _bad(f"topic {channel.topic!r} is not an agent's key")
    return parts[3]


def _data(channel: Channel, record: Msg) -> JSONObject:
    data = _json(record.data, f"a message on {channel.topic}")
    if not isinstance(data, dict):
        raise _bad(f"a message on {channel.topic} is not a map")
    return data


def _validated(channel: Channel, data: JSONObject, model: type[BaseModel]) -> JSONObject:
    """``data`` checked with the wire's model, as the model has it (types as the model says)."""
    try:
        out: JSONObject = model.model_validate(data).model_dump()
    except ValidationError as exc:
        raise _bad(f"a message on {channel.topic} is not a {model.__name__}: {_first_error(exc)}") from None
    return out


def _message(channel: Channel, record: Msg, model: type[BaseModel]) -> JSONObject:
    return _validated(channel, _data(channel, record), model)


def _fault(channel: Channel, record: Msg) -> JSONObject:
    """A fault record: the receiver (an agent id) and a FaultMsg."""
    data = _data(channel, record)
    receiver = data.pop("receiver", None)
    if not isinstance(receiver, str) or not 0 < len(receiver) <= MAX_ID:
        raise _bad(f"a message on {channel.topic} names no receiver")
    fault = _validated(channel, data, FaultMsg)
    if fault["kind"] == "delay" and not (fault["t_apply"] is not None and fault["t_apply"] >= fault["t"]):
        raise _bad(f"a delay on {channel.topic} is applied before it was sent (t_apply < t)")
    return {"receiver": receiver, **fault}
