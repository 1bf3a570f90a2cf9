"""Wire messages: pydantic models at the edge, msgpack on the wire.

Decoding validates: it returns a model or raises :class:`BadMessage` (garbage bytes, wrong
schema, non-finite numbers, out-of-range integers, wall times outside [0, MAX_WALL] s (they
become MCAP's unsigned nanoseconds), vectors longer than any network's dimension, ids longer
than a key chunk may be, a payload larger than its kind's limit, checked before it is
unpacked). Checks that need the receiver's state (dimension, increasing seq, time
not before the receiver's) are the receiver's; they raise or count the same way.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypeVar

import msgpack
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from bus.plan import Cause, EventKind, Plan, Tag

# Bounds at the edge. A seq fits the MCAP record's 32-bit sequence field; an x_hat has at most
# the largest dimension a topology may have (topology.limits.MAX_DIMENSION).
MAX_SEQ = 2**32 - 1
MAX_VECTOR = 64
MAX_ID = 256
# A wall time (seconds since the epoch) becomes an MCAP time, unsigned 64-bit nanoseconds: every
# ``wall`` is bounded at the edge to [0, 1e10] s (the year 2286), so that 1e9 wall < 2^64 always.
MAX_WALL = 1e10
# Payload sizes, in bytes, before unpacking. A summary grows with the run (trigger times and
# the states since the last saturation): 64 MiB holds millions of events.
MAX_PAYLOAD = {"StateMsg": 4096, "PlanMsg": 2048, "GrantMsg": 2048, "ControlMsg": 1024,
               "FaultMsg": 2048, "ReportMsg": 1 << 20, "SummaryMsg": 64 << 20}  # fmt: skip

Seq = Annotated[int, Field(ge=0, le=MAX_SEQ)]
Id = Annotated[str, Field(min_length=1, max_length=MAX_ID)]
Count = Annotated[int, Field(ge=0, le=2**63 - 1)]
Wall = Annotated[float, Field(ge=0.0, le=MAX_WALL)]


class BadMessage(ValueError):
    """A message on the bus that cannot be accepted; the text says why, in one line."""


class WireMessage(BaseModel):
    # allow_inf_nan=False: every float must be finite, checked inside pydantic-core (a Python
    # validator per field cost a call back into Python on every message of every step).
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)


class StateMsg(WireMessage):
    """A broadcast: seq (1, 2, ...), sim time of the trigger, x_hat, the sender's wall time."""

    seq: int = Field(ge=1, le=MAX_SEQ)
    t: float = Field(ge=0.0)
    x_hat: list[float] = Field(min_length=1, max_length=MAX_VECTOR)
    wall: Wall


class PlanMsg(WireMessage):
    """Virtual clock: the agent's next event after it handled ``cause`` (``t_next`` None: none).

    ``cause``: ``start`` (the initial plan, after all initial broadcasts), ``state`` (the
    broadcast ``cause_agent``/``cause_seq``, its own or a neighbour's), ``deliver`` (a granted
    delivery of that copy). The next event is a firing or the delivery of a held copy
    (``next_sender``, ``next_seq``).
    """

    cause: Literal["start", "state", "deliver"]
    cause_agent: Id | None
    cause_seq: Seq
    t_next: float | None
    next_kind: Literal["fire", "deliver"] | None = None
    next_sender: Id | None = None
    next_seq: Seq = 0
    wall: Wall


class GrantMsg(WireMessage):
    """Virtual clock: what agent ``agent`` does at sim time ``t``.

    ``fire``: broadcast as number ``seq``; ``deliver``: apply the held copy (``sender``,
    ``seq``); ``crash``: report and die; ``kill``: the coordinator holds the crash report.
    """

    step: Count
    agent: Id
    kind: Literal["fire", "deliver", "crash", "kill"] = "fire"
    t: float = Field(ge=0.0)
    seq: Seq
    sender: Id | None = None
    wall: Wall


class FaultMsg(WireMessage):
    """What the fault layer did to one copy at its receiver (the key names the receiver), or
    the receiver's own crash: ``drop``, ``delay`` (held until ``t_apply``), ``stale``, ``crash``."""

    kind: Literal["drop", "delay", "stale", "crash"]
    sender: Id | None
    seq: Seq
    t: float = Field(ge=0.0)  # the copy's stamp, or the crash time
    t_apply: float | None = None
    wall: Wall


class ControlMsg(WireMessage):
    """Start or stop a run (``t_end``: the horizon every agent flows to at stop); ``done``
    releases agents and recorder once the coordinator holds every summary and the report."""

    kind: Literal["start", "stop", "done"]
    t_end: float = Field(gt=0.0)
    wall: Wall
    # the real-time clock: sim time = speed (wall - t0), t0 on the coordinator's wall clock
    t0: Wall | None = None
    speed: float = Field(default=1.0, gt=0.0)


class SummaryMsg(WireMessage):
    """An agent's end-of-run report."""

    pid: Count
    broadcasts: Annotated[int, Field(ge=1, le=MAX_SEQ)]
    trigger_times: list[float]
    final_state: list[float] = Field(min_length=1, max_length=MAX_VECTOR)
    psi: float
    saturated_until: float
    rejected: Count
    received: Count
    received_from: dict[Id, Count]
    lateness: list[float]  # real-time clock: per broadcast, wall fired - wall planned (s)
    max_rss_kb: int  # peak resident memory of the agent process (VmHWM)
    rss_anon_kb: int  # the process's own memory, without shared library pages
    wall: Wall
    handled: Count = 0  # state and clock messages handled, and the CPU time they took
    handler_cpu_s: float = 0.0
    keepalives: Count = 0
    psi_restarts: Count = 0  # real time: psi restarted after a late firing (core rule 9)
    crashed: float | None = None  # the crash time of an agent that crashed
    finished_at: float = 0.0
    # sender -> its copies at this receiver: delivered, dropped, delayed, stale
    links: dict[Id, dict[Annotated[str, Field(max_length=16)], Count]] = Field(default_factory=dict)
    since_saturation: list[list[float]] = Field(default_factory=list)  # [t, *x, *s] rows
    delivery_delay: list[float] = Field(default_factory=list)  # real time: per applied copy, sim s
    # real time: every copy applied, as (sender, seq, sim time applied): what `report` replays
    applied: list[tuple[Id, Seq, float]] = Field(default_factory=list)


class _Strict(WireMessage):
    # A verdict is never coerced: "yes" is not True.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class AgentCheck(_Strict):
    """The recorder's verdict on one agent's count."""

    recorded: Count
    sent: Count | None
    missing_seqs: list[Seq] = Field(max_length=20)  # the first of them
    repeated: Count
    ok: bool
    missing: Count = 0  # how many of 1..sent were not recorded
    above_sent: Count = 0  # distinct seqs recorded above the count its summary gives


class ReportMsg(_Strict):
    """The recorder's verification on ``recorder/report``. Its ``recording`` is the recorder's
    word for where it wrote; the launcher never opens a path that came off the wire."""

    ok: bool
    recorded_broadcasts: Count
    sent_broadcasts: Count
    agents: dict[Id, AgentCheck]
    rejected: Count
    complete: bool
    recording: str = Field(max_length=4096)
    error: str | None = Field(default=None, max_length=1000)  # the recorder could not finish
    # when ok is false: which members' counts disagree, and how, in one line
    disagreement: str | None = Field(default=None, max_length=2000)


M = TypeVar("M", bound=WireMessage)


def encode(msg: WireMessage) -> bytes:
    """msgpack of the model's fields (floats travel as IEEE doubles: exact)."""
    out: bytes = msgpack.packb(msg.model_dump(), use_bin_type=True)
    return out


def encode_state(seq: int, t: float, x_hat: list[float], wall: float) -> bytes:
    """msgpack of a :class:`StateMsg` from its fields, without building the model: the hot path
    of every broadcast (the receivers validate it; a test checks it decodes as a StateMsg)."""
    out: bytes = msgpack.packb({"seq": seq, "t": t, "x_hat": x_hat, "wall": wall})
    return out


def encode_plan(
    cause: str, cause_agent: str | None, cause_seq: int, t_next: float | None, next_kind: str | None,
    next_sender: str | None, next_seq: int, wall: float,
) -> bytes:  # fmt: skip
    """msgpack of a :class:`PlanMsg` from its fields (the hot path of every step, as above)."""
    out: bytes = msgpack.packb(
        {"cause": cause, "cause_agent": cause_agent, "cause_seq": cause_seq, "t_next": t_next,
         "next_kind": next_kind, "next_sender": next_sender, "next_seq": next_seq, "wall": wall}
    )  # fmt: skip
    return out


def encode_grant(
    step: int, agent: str, kind: str, t: float, seq: int, sender: str | None, wall: float
) -> bytes:
    """msgpack of a :class:`GrantMsg` from its fields (the coordinator's hot path, as above)."""
    out: bytes = msgpack.packb(
        {"step": step, "agent": agent, "kind": kind, "t": t, "seq": seq, "sender": sender, "wall": wall}
    )
    return out


def encode_obj(obj: Any) -> bytes:
    """msgpack of plain data (configs and run descriptions)."""
    out: bytes = msgpack.packb(obj, use_bin_type=True)
    return out


def decode_obj(payload: bytes) -> Any:
    """Plain data from msgpack, or BadMessage."""
    try:
        return msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise BadMessage(f"not msgpack ({exc.__class__.__name__})") from None


def decode(model: type[M], payload: bytes) -> M:
    """Decode and validate ``payload`` as ``model``, or raise BadMessage."""
    limit = MAX_PAYLOAD.get(model.__name__, 1 << 20)
    if len(payload) > limit:
        raise BadMessage(f"{model.__name__}: {len(payload)} bytes, more than the limit of {limit}")
    data = decode_obj(payload)
    if not isinstance(data, dict):
        raise BadMessage(f"expected a map for {model.__name__}, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or model.__name__
        raise BadMessage(f"{model.__name__}.{where}: {err['msg']}") from None


# -- the plan's codec: bus.plan's vocabulary on the wire (ids, not ranks) -----------------------
_CAUSE_NAMES = {Cause.START: "start", Cause.STATE: "state", Cause.DELIVER: "deliver"}
_CAUSES = {name: cause for cause, name in _CAUSE_NAMES.items()}


def encode_answer(
    cause: Cause, cause_agent: str | None, cause_seq: int, plan: Plan | None,
    sender_of: Mapping[int, str], wall: float,
) -> bytes:  # fmt: skip
    """An agent's answer on its ``plan`` key: ``plan`` tagged with what it answers, by id.

    ``sender_of`` gives the id of a delivery's sender from its rank.
    """
    name = _CAUSE_NAMES[cause]
    if plan is None:
        return encode_plan(name, cause_agent, cause_seq, None, None, None, 0, wall)
    if plan.kind == EventKind.DELIVER:
        sender = sender_of[plan.sender]
        return encode_plan(name, cause_agent, cause_seq, plan.t, "deliver", sender, plan.seq, wall)
    return encode_plan(name, cause_agent, cause_seq, plan.t, "fire", None, 0, wall)


def decode_answer(msg: PlanMsg, index: Mapping[str, int]) -> tuple[Tag, Plan | None] | None:
    """The tag and plan of a decoded answer, by rank (``index``: id -> rank); None if it names
    an agent the run does not have."""
    if msg.cause_agent is None:
        who = -1
    else:
        known = index.get(msg.cause_agent)
        if known is None:
            return None
        who = known
    tag = Tag(_CAUSES[msg.cause], who, msg.cause_seq)
    if msg.t_next is None:
        return tag, None
    if msg.next_kind == "deliver":
        sender = index.get(msg.next_sender or "")
        if sender is None:
            return None
        return tag, Plan(msg.t_next, EventKind.DELIVER, sender, msg.next_seq)
    return tag, Plan(msg.t_next, EventKind.FIRE, -1, 0)
