"""The hot messages' codec, lean: msgpack and the checks written out, no pydantic imported.

Every agent process decodes a neighbour's state, a grant and a control message, and encodes its
broadcasts, plans, fault records, log lines and summary, and the coordinator decodes every plan:
this module is all they need of the wire, so that an agent process imports neither pydantic nor
the models (about 11 MiB and 120 ms of start-up per process, measured in docs/architecture.md).

The contract stays :mod:`etswarm.bus.messages`' models (they also give the recording's schemas): the
decoders here accept exactly what ``decode(StateMsg | PlanMsg | GrantMsg | ControlMsg, ...)``
accepts, with the same values and the same one-line refusal, word for word
(tests/test_wire_lean.py holds the two to one verdict, on drawn and on edge inputs).

Rules of a decode (pydantic's strict mode, in its order):

1. A payload over its kind's byte limit is refused before it is unpacked; then it must be
   msgpack of a map.
2. Fields in the model's order; the first bad one is the refusal: missing and required, the
   wrong type (an int is an integer, never a bool or a float; a number is an int or a finite
   float; a string is a str), then its bounds. A list longer than its limit is refused by its
   length alone, then its items in order, then its least length.
3. Then a key the model does not have.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final, NamedTuple, TypeVar, cast

import msgpack

# Bounds at the edge. A seq fits the MCAP record's 32-bit sequence field; an x_hat has at most
# the largest dimension a topology may have (etswarm.topology.limits.MAX_DIMENSION).
MAX_SEQ = 2**32 - 1
MAX_VECTOR = 64
MAX_ID = 256
MAX_COUNT = 2**63 - 1
# A wall time (seconds since the epoch) becomes an MCAP time, unsigned 64-bit nanoseconds: every
# ``wall`` is bounded at the edge to [0, 1e10] s (the year 2286), so that 1e9 wall < 2^64 always.
MAX_WALL = 1e10
# Payload sizes, in bytes, before unpacking. A summary grows with the run (trigger times and
# the states since the last saturation): 64 MiB holds millions of events.
MAX_PAYLOAD = {"StateMsg": 4096, "PlanMsg": 2048, "GrantMsg": 2048, "ControlMsg": 1024,
               "FaultMsg": 2048, "LogMsg": 4096, "ReportMsg": 1 << 20, "SummaryMsg": 64 << 20}  # fmt: skip
MAX_LOG_TEXT, MAX_LOG_LINES = 1000, 200  # agent/<id>/log: characters a line; lines a run (then "N more")

_MISSING = object()


class BadMessage(ValueError):
    """A message on the bus that cannot be accepted; the text says why, in one line."""


class State(NamedTuple):
    """A decoded broadcast (:class:`etswarm.bus.messages.StateMsg`)."""

    seq: int
    t: float
    x_hat: list[float]
    wall: float


class Grant(NamedTuple):
    """A decoded grant (:class:`etswarm.bus.messages.GrantMsg`)."""

    step: int
    agent: str
    kind: str
    t: float
    seq: int
    sender: str | None
    wall: float


class Control(NamedTuple):
    """A decoded control message (:class:`etswarm.bus.messages.ControlMsg`)."""

    kind: str
    t_end: float
    wall: float
    t0: float | None
    speed: float


class Answer(NamedTuple):
    """A decoded plan (:class:`etswarm.bus.messages.PlanMsg`)."""

    cause: str
    cause_agent: str | None
    cause_seq: int
    t_next: float | None
    next_kind: str | None
    next_sender: str | None
    next_seq: int
    wall: float
    t_bound: float | None = None


# -- plain data ---------------------------------------------------------------------------------
# One packer for the process: ``msgpack.packb`` is a Python function making a Packer per call
# (an interpreted frame and a buffer per message sent). Packer.pack runs without handing the
# GIL over for this data (maps, lists, str, float, int, None), so threads never share a packing
# half done, and it empties its buffer when a packing fails. Its defaults are packb's
# (use_bin_type=True, doubles): the same bytes.
_pack: Final = msgpack.Packer().pack
# A decoder makes its message per message: tuple.__new__ skips NamedTuple's __new__, a Python frame.
_new_tuple: Final = tuple.__new__


def as_dict(msg: State | Grant | Control | Answer) -> dict[str, object]:
    """A decoded message's fields as a map, in their order (NamedTuple's ``_asdict`` is a Python
    frame; the recorder writes one per message)."""
    return dict(zip(msg._fields, msg, strict=True))


def encode_obj(obj: object) -> bytes:
    """msgpack of plain data (configs and run descriptions)."""
    out: bytes = _pack(obj)
    return out


def decode_obj(payload: bytes) -> object:
    """Plain data from msgpack, or BadMessage."""
    try:
        data: object = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        return data
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise BadMessage(f"not msgpack ({exc.__class__.__name__})") from None


def unpack_map(name: str, payload: bytes) -> dict[object, object]:
    """Rule 1: the payload's map, after its size (``name``: the model's name)."""
    limit = MAX_PAYLOAD.get(name, 1 << 20)
    if len(payload) > limit:
        raise BadMessage(f"{name}: {len(payload)} bytes, more than the limit of {limit}")
    data = decode_obj(payload)
    if not isinstance(data, dict):
        raise BadMessage(f"expected a map for {name}, got {type(data).__name__}")
    return data


_T = TypeVar("_T")


# -- field checks (rule 2): each returns the value or the reason it is refused ------------------
class _Refused(Exception):
    def __init__(self, where: str, why: str) -> None:
        self.where, self.why = where, why


def _refusal(name: str, r: _Refused) -> BadMessage:
    return BadMessage(f"{name}.{r.where or name}: {r.why}")  # an empty key: pydantic names the model


def _int(v: object, lo: int, hi: int, where: str) -> int:
    if type(v) is not int:
        raise _Refused(where, "Input should be a valid integer")
    if v < lo:
        raise _Refused(where, f"Input should be greater than or equal to {lo}")
    if v > hi:
        raise _Refused(where, f"Input should be less than or equal to {hi}")
    return v


def _number(v: object, where: str) -> float:
    kind = type(v)
    if kind is float:
        x = cast(float, v)
        if not math.isfinite(x):
            raise _Refused(where, "Input should be a finite number")
        return x
    if kind is int:
        return float(cast(int, v))
    raise _Refused(where, "Input should be a valid number")


def _time(v: object, where: str) -> float:
    """A sim time: a number >= 0."""
    x = _number(v, where)
    if x < 0.0:
        raise _Refused(where, "Input should be greater than or equal to 0")
    return x


def _wall(v: object, where: str) -> float:
    x = _time(v, where)
    if x > MAX_WALL:
        raise _Refused(where, "Input should be less than or equal to 10000000000")
    return x


def _positive(v: object, where: str) -> float:
    x = _number(v, where)
    if not x > 0.0:
        raise _Refused(where, "Input should be greater than 0")
    return x


def _ident(v: object, where: str) -> str:
    if type(v) is not str:
        raise _Refused(where, "Input should be a valid string")
    if not v:
        raise _Refused(where, "String should have at least 1 character")
    if len(v) > MAX_ID:
        raise _Refused(where, f"String should have at most {MAX_ID} characters")
    return v


def _choice(v: object, choices: tuple[str, ...], where: str) -> str:
    if type(v) is str and v in choices:
        return v
    quoted = [f"'{c}'" for c in choices]
    raise _Refused(where, f"Input should be {', '.join(quoted[:-1])} or {quoted[-1]}")


def _vector(v: object, where: str) -> list[float]:
    if type(v) is not list:
        raise _Refused(where, "Input should be a valid list")
    if len(v) > MAX_VECTOR:
        raise _Refused(where, f"List should have at most {MAX_VECTOR} items after validation, not {len(v)}")
    # a finite float as it is; anything else to _number, naming its place (no string per item)
    out = [
        x if type(x) is float and math.isfinite(x) else _number(x, f"{where}.{k}") for k, x in enumerate(v)
    ]
    if not out:
        raise _Refused(where, "List should have at least 1 item after validation, not 0")
    return out


def _field(data: dict[object, object], name: str, default: object = _MISSING) -> object:
    v = data.get(name, _MISSING)
    if v is _MISSING:
        if default is _MISSING:
            raise _Refused(name, "Field required")
        return default
    return v


def _no_extra(data: dict[object, object], fields: frozenset[str]) -> None:
    for key in data:
        if key not in fields:
            raise _Refused(str(key), "Extra inputs are not permitted")


# -- the decoders ---------------------------------------------------------------------------------
_STATE, _GRANT, _CONTROL, _ANSWER = (frozenset(m._fields) for m in (State, Grant, Control, Answer))
_GRANT_KINDS, _CONTROL_KINDS = ("fire", "deliver", "crash", "kill"), ("start", "stop", "done")
_CAUSE_KINDS, _NEXT_KINDS = ("start", "state", "deliver"), ("fire", "deliver")


def decode_state(payload: bytes) -> State:
    """A neighbour's broadcast, checked (rules above), or BadMessage."""
    data = unpack_map("StateMsg", payload)
    try:
        msg = _new_tuple(State, (
            _int(_field(data, "seq"), 1, MAX_SEQ, "seq"),
            _time(_field(data, "t"), "t"),
            _vector(_field(data, "x_hat"), "x_hat"),
            _wall(_field(data, "wall"), "wall"),
        ))  # fmt: skip
        if len(data) != 4:
            _no_extra(data, _STATE)
    except _Refused as r:
        raise _refusal("StateMsg", r) from None
    return msg


def decode_grant(payload: bytes) -> Grant:
    """A grant on this agent's ``clock`` key, checked, or BadMessage."""
    data = unpack_map("GrantMsg", payload)
    try:
        msg = _new_tuple(Grant, (
            _int(_field(data, "step"), 0, MAX_COUNT, "step"),
            _ident(_field(data, "agent"), "agent"),
            _choice(_field(data, "kind", "fire"), _GRANT_KINDS, "kind"),
            _time(_field(data, "t"), "t"),
            _int(_field(data, "seq"), 0, MAX_SEQ, "seq"),
            _optional(_ident, _field(data, "sender", None), "sender"),
            _wall(_field(data, "wall"), "wall"),
        ))  # fmt: skip
        _no_extra(data, _GRANT)
    except _Refused as r:
        raise _refusal("GrantMsg", r) from None
    return msg


def _optional(check: Callable[..., _T], v: object, *args: object) -> _T | None:
    return None if v is None else check(v, *args)


def decode_control(payload: bytes) -> Control:
    """A ``control`` message (start, stop, done), checked, or BadMessage."""
    data = unpack_map("ControlMsg", payload)
    try:
        msg = Control(
            _choice(_field(data, "kind"), _CONTROL_KINDS, "kind"),
            _positive(_field(data, "t_end"), "t_end"),
            _wall(_field(data, "wall"), "wall"),
            _optional(_wall, _field(data, "t0", None), "t0"),
            _positive(_field(data, "speed", 1.0), "speed"),
        )
        _no_extra(data, _CONTROL)
    except _Refused as r:
        raise _refusal("ControlMsg", r) from None
    return msg


def decode_plan(payload: bytes) -> Answer:
    """An agent's answer on its ``plan`` key, checked, or BadMessage."""
    data = unpack_map("PlanMsg", payload)
    try:
        msg = _new_tuple(Answer, (
            _choice(_field(data, "cause"), _CAUSE_KINDS, "cause"),
            _optional(_ident, _field(data, "cause_agent"), "cause_agent"),
            _int(_field(data, "cause_seq"), 0, MAX_SEQ, "cause_seq"),
            _optional(_number, _field(data, "t_next"), "t_next"),
            _optional(_choice, _field(data, "next_kind", None), _NEXT_KINDS, "next_kind"),
            _optional(_ident, _field(data, "next_sender", None), "next_sender"),
            _int(_field(data, "next_seq", 0), 0, MAX_SEQ, "next_seq"),
            _wall(_field(data, "wall"), "wall"),
            _optional(_number, _field(data, "t_bound", None), "t_bound"),
        ))  # fmt: skip
        _no_extra(data, _ANSWER)
    except _Refused as r:
        raise _refusal("PlanMsg", r) from None
    return msg


# -- the encoders: the models' fields, in their order, without building a model -------------------
def encode_state(seq: int, t: float, x_hat: list[float], wall: float) -> bytes:
    """msgpack of a :class:`etswarm.bus.messages.StateMsg` from its fields: the hot path of every
    broadcast."""
    out: bytes = _pack({"seq": seq, "t": t, "x_hat": x_hat, "wall": wall})
    return out


def encode_plan(
    cause: str, cause_agent: str | None, cause_seq: int, t_next: float | None, next_kind: str | None,
    next_sender: str | None, next_seq: int, wall: float, t_bound: float | None = None,
) -> bytes:  # fmt: skip
    """msgpack of a :class:`etswarm.bus.messages.PlanMsg` from its fields (the hot path of every step)."""
    out: bytes = _pack(
        {"cause": cause, "cause_agent": cause_agent, "cause_seq": cause_seq, "t_next": t_next,
         "next_kind": next_kind, "next_sender": next_sender, "next_seq": next_seq, "wall": wall,
         "t_bound": t_bound}
    )  # fmt: skip
    return out


def encode_grant(
    step: int, agent: str, kind: str, t: float, seq: int, sender: str | None, wall: float
) -> bytes:
    """msgpack of a :class:`etswarm.bus.messages.GrantMsg` from its fields (the coordinator's hot path)."""
    out: bytes = _pack(
        {"step": step, "agent": agent, "kind": kind, "t": t, "seq": seq, "sender": sender, "wall": wall}
    )
    return out


def encode_fault(
    kind: str, sender: str | None, seq: int, t: float, t_apply: float | None, wall: float
) -> bytes:
    """msgpack of a :class:`etswarm.bus.messages.FaultMsg` from its fields."""
    return encode_obj({"kind": kind, "sender": sender, "seq": seq, "t": t, "t_apply": t_apply, "wall": wall})


def encode_log(t: float | None, level: str, text: str) -> bytes:
    """msgpack of a :class:`etswarm.bus.messages.LogMsg` (a line of an agent's log), cut to MAX_LOG_TEXT."""
    return encode_obj({"t": t, "level": level, "text": text[:MAX_LOG_TEXT]})


# Every field of a summary (:class:`etswarm.bus.messages.SummaryMsg`), in its order, with its default
# (REQUIRED: none); the agent fills them in (etswarm.agents.summary), the coordinator validates the model.
REQUIRED: object = _MISSING
SUMMARY_FIELDS: dict[str, object] = {
    "pid": REQUIRED, "broadcasts": REQUIRED, "trigger_times": REQUIRED, "final_state": REQUIRED,
    "psi": REQUIRED, "saturated_until": REQUIRED, "rejected": REQUIRED, "received": REQUIRED,
    "received_from": REQUIRED, "lateness": REQUIRED, "max_rss_kb": REQUIRED, "rss_anon_kb": REQUIRED,
    "wall": REQUIRED, "handled": 0, "handler_cpu_s": 0.0, "keepalives": 0, "psi_restarts": 0,
    "crashed": None, "finished_at": 0.0, "links": {}, "since_saturation": [], "delivery_delay": [],
    "applied": [],
}  # fmt: skip  (the defaults are packed, never changed)
