"""Wire messages: pydantic models at the edge, msgpack on the wire.

Decoding validates: it returns a model or raises :class:`BadMessage` (garbage bytes, wrong
schema, non-finite numbers, out-of-range integers, wall times outside [0, MAX_WALL] s (they
become MCAP's unsigned nanoseconds), vectors longer than any network's dimension, ids longer
than a key chunk may be, a payload larger than its kind's limit, checked before it is
unpacked). Checks that need the receiver's state (dimension, increasing seq, time
not before the receiver's) are the receiver's; they raise or count the same way.
"""

from __future__ import annotations

from typing import Annotated, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from etswarm.bus.answers import decode_answer, encode_answer
from etswarm.bus.wire import (
    MAX_COUNT,
    MAX_ID,
    MAX_LOG_LINES,
    MAX_LOG_TEXT,
    MAX_PAYLOAD,
    MAX_SEQ,
    MAX_VECTOR,
    MAX_WALL,
    BadMessage,
    decode_obj,
    encode_grant,
    encode_obj,
    encode_plan,
    encode_state,
    unpack_map,
)

__all__ = [  # the models, and what the rest of the project takes from etswarm.bus.wire through here
    "MAX_ID", "MAX_LOG_LINES", "MAX_LOG_TEXT", "MAX_PAYLOAD", "MAX_SEQ", "MAX_VECTOR", "MAX_WALL",
    "AgentCheck", "BadMessage", "ControlMsg", "FaultMsg", "GrantMsg", "LogMsg", "PlanMsg", "ReportMsg",
    "StateMsg", "SummaryMsg", "WireMessage", "decode", "decode_answer", "decode_obj", "encode",
    "encode_answer", "encode_grant", "encode_obj", "encode_plan", "encode_state",
]  # fmt: skip

Seq = Annotated[int, Field(ge=0, le=MAX_SEQ)]
Id = Annotated[str, Field(min_length=1, max_length=MAX_ID)]
Count = Annotated[int, Field(ge=0, le=MAX_COUNT)]
Wall = Annotated[float, Field(ge=0.0, le=MAX_WALL)]


class WireMessage(BaseModel):
    # allow_inf_nan=False: every float must be finite, checked inside pydantic-core (a Python
    # validator per field cost a call back into Python on every message of every step).
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)


class _Hot(WireMessage):
    # The hot messages are strict (an int is never a bool, a float or a string): the lean codec
    # (etswarm.bus.wire) decodes them to the same verdict without pydantic.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class StateMsg(_Hot):
    """A broadcast: seq (1, 2, ...), sim time of the trigger, x_hat, the sender's wall time."""

    seq: int = Field(ge=1, le=MAX_SEQ)
    t: float = Field(ge=0.0)
    x_hat: list[float] = Field(min_length=1, max_length=MAX_VECTOR)
    wall: Wall


class PlanMsg(_Hot):
    """Virtual clock: the agent's next event after it handled ``cause`` (``t_next`` None: none).

    ``cause``: ``start`` (the initial plan, after all initial broadcasts), ``state`` (the
    broadcast ``cause_agent``/``cause_seq``, its own or a neighbour's), ``deliver`` (a granted
    delivery of that copy). The next event is a firing or the delivery of a held copy
    (``next_sender``, ``next_seq``). ``t_bound``: no firing of the agent before it, whatever its
    neighbours broadcast (its law's lookahead; None: none), which the virtual clock batches by.
    """

    cause: Literal["start", "state", "deliver"]
    cause_agent: Id | None
    cause_seq: Seq
    t_next: float | None
    next_kind: Literal["fire", "deliver"] | None = None
    next_sender: Id | None = None
    next_seq: Seq = 0
    wall: Wall
    t_bound: float | None = None


class GrantMsg(_Hot):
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


class ControlMsg(_Hot):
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
    psi: float | None  # the law's internal variable at the end (None: a law without one)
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


class LogMsg(_Strict):
    """A line of an agent's log on ``agent/<id>/log`` (the key names the agent): its sim time
    (None: before the start), its level and its text (encoded by :func:`etswarm.bus.wire.encode_log`)."""

    t: float | None = Field(ge=0.0)
    level: Literal["info", "warning", "error"]
    text: str = Field(max_length=MAX_LOG_TEXT)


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
    return encode_obj(msg.model_dump())


def decode(model: type[M], payload: bytes) -> M:
    """Decode and validate ``payload`` as ``model``, or raise BadMessage."""
    data = unpack_map(model.__name__, payload)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or model.__name__
        raise BadMessage(f"{model.__name__}.{where}: {err['msg']}") from None
