"""Checks on what a recording holds, as :func:`etswarm.recorder.mcap_io.read_recording` reads it: the run
description, the verification, and every counted message with the wire's models."""

from __future__ import annotations

import json
import math
from typing import cast

from mcap.records import Channel, Metadata
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from etswarm.bus.data import JSONValue
from etswarm.bus.keys import check_chunk
from etswarm.bus.messages import MAX_ID, FaultMsg, StateMsg
from etswarm.recorder.mcap_records import Msg
from etswarm.recorder.records import FaultRecord, RunDocument, StateRecord, Verdict
from etswarm.recorder.topics import agent_of_topic
from etswarm.topology.laws import LawError, law_from_document


class RecordingError(ValueError):
    """A file that is not an etswarm recording, or over a reading limit; the text says why, in
    one line (:class:`RecordingTooLarge` names the limit and how to raise it)."""


class RecordingTooLarge(RecordingError):
    """A recording over a reading limit (``etswarm.topology.limits``: ETSWARM_MAX_RECORDING_BYTES,
    ETSWARM_MAX_MESSAGES, or 256 MiB for one chunk)."""


def parse_json(text: str | bytes, what: str) -> JSONValue:
    try:
        value: JSONValue = json.loads(text)
        return value
    except (ValueError, RecursionError):  # JSONDecodeError, bad UTF-8, 4300-digit ints; nesting
        raise RecordingError(f"not an etswarm recording ({what} is not JSON)") from None


def metadata_values(record: Metadata, strings: frozenset[str] = frozenset()) -> dict[str, JSONValue]:
    """A metadata record's values: each the JSON its text holds, except for the keys in
    ``strings``, whose text is the value (a recording made before plain strings has them as
    JSON strings, which start with a quote: no run id, clock or security kind does)."""
    out: dict[str, JSONValue] = {}
    for k, v in record.metadata.items():
        plain = k in strings and not v.startswith('"')
        out[k] = v if plain else parse_json(v, f"{record.name} metadata '{k}'")
    return out


# The run description's fields that are strings (plain text in the metadata).
RUN_STRINGS = frozenset({"run_id", "clock", "security"})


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


def run_description(run: dict[str, JSONValue]) -> RunDocument:
    for key, types in _RUN_FIELDS.items():
        value = run.get(key)
        if key not in run:
            raise _bad(f"run metadata '{key}' is missing")
        if not isinstance(value, types) or isinstance(value, bool):
            got, want = _KIND.get(type(value), type(value).__name__), _KIND[types[0]]
            raise _bad(f"run metadata '{key}' is a {got}, not a {want}")
    run_id, agents, t_end = run["run_id"], run["agents"], run["t_end"]
    try:
        check_chunk("run id", str(run_id))
    except ValueError:
        raise _bad("run metadata 'run_id' is not a run id (a key chunk)") from None
    if not isinstance(agents, list) or not all(isinstance(a, str) for a in agents):
        raise _bad("run metadata 'agents' is not a list of ids")
    if not (isinstance(t_end, int | float) and math.isfinite(t_end) and t_end > 0):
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
    try:
        law_from_document(run.get("law"))  # a recording made before the laws has none: the paper's
    except LawError as exc:
        raise _bad(f"run metadata 'law' is not a law: {exc}") from None
    return cast(RunDocument, run)  # the fields and their types checked above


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


def verification_of(data: dict[str, JSONValue]) -> Verdict:
    try:
        checked = _Verification.model_validate(data)
    except ValidationError as exc:
        raise _bad(f"verification metadata: {_first_error(exc)}") from None
    return cast(Verdict, {k: v for k, v in checked.model_dump().items() if k in data})


def _first_error(exc: ValidationError) -> str:
    """The first problem pydantic found, as ``field.path: what`` (one line, short)."""
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "the message"
    return " ".join(f"{where}: {err['msg']}"[:160].split())


def agent_of(channel: Channel) -> str:
    """The agent an agent's channel names (``/agent/<id>/...``, or an older recording's key)."""
    agent = agent_of_topic(channel.topic)
    if agent is None:
        raise _bad(f"topic {channel.topic!r} is not an agent's topic")
    return agent


def _data(channel: Channel, record: Msg) -> dict[str, JSONValue]:
    data = parse_json(record.data, f"a message on {channel.topic}")
    if not isinstance(data, dict):
        raise _bad(f"a message on {channel.topic} is not a map")
    return data


def _validated(channel: Channel, data: dict[str, JSONValue], model: type[BaseModel]) -> dict[str, JSONValue]:
    """``data`` checked with the wire's model, as the model has it (types as the model says)."""
    try:
        out: dict[str, JSONValue] = model.model_validate(data).model_dump()
    except ValidationError as exc:
        raise _bad(f"a message on {channel.topic} is not a {model.__name__}: {_first_error(exc)}") from None
    return out


def message(channel: Channel, record: Msg, model: type[BaseModel]) -> dict[str, JSONValue]:
    """A message checked with the wire's ``model``."""
    return _validated(channel, _data(channel, record), model)


def state_message(channel: Channel, record: Msg) -> StateRecord:
    """A broadcast: a StateMsg, with the recorder's ``sigma_x_hat`` (derived, never counted) set
    aside."""
    data = _data(channel, record)
    data.pop("sigma_x_hat", None)
    return cast(StateRecord, _validated(channel, data, StateMsg))


def fault_record(channel: Channel, record: Msg) -> FaultRecord:
    """A fault record: the receiver (an agent id) and a FaultMsg."""
    data = _data(channel, record)
    receiver = data.pop("receiver", None)
    if not isinstance(receiver, str) or not 0 < len(receiver) <= MAX_ID:
        raise _bad(f"a message on {channel.topic} names no receiver")
    fault = cast(FaultRecord, {"receiver": receiver, **_validated(channel, data, FaultMsg)})
    t_apply = fault["t_apply"]
    if fault["kind"] == "delay" and not (t_apply is not None and t_apply >= fault["t"]):
        raise _bad(f"a delay on {channel.topic} is applied before it was sent (t_apply < t)")
    return fault
