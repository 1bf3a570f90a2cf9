"""Wire messages: pydantic models at the edge, msgpack on the wire.

Decoding validates: it returns a model or raises :class:`BadMessage` (garbage bytes, wrong
schema, non-finite numbers). Checks that need the receiver's state (dimension, increasing seq,
time not before the receiver's) are the receiver's; they raise or count the same way.
"""

from __future__ import annotations

from typing import Any, Literal, TypeVar

import msgpack
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class BadMessage(ValueError):
    """A message on the bus that cannot be accepted; the text says why, in one line."""


class _Wire(BaseModel):
    # allow_inf_nan=False: every float must be finite, checked inside pydantic-core (a Python
    # validator per field cost a call back into Python on every message of every step).
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)


class StateMsg(_Wire):
    """A broadcast: seq (1, 2, ...), sim time of the trigger, x_hat, the sender's wall time."""

    seq: int = Field(ge=1)
    t: float = Field(ge=0.0)
    x_hat: list[float] = Field(min_length=1)
    wall: float


class PlanMsg(_Wire):
    """Virtual clock: the agent's next event after it handled ``cause`` (``t_next`` None: none).

    ``cause``: ``start`` (the initial plan, after all initial broadcasts), ``state`` (the
    broadcast ``cause_agent``/``cause_seq``, its own or a neighbour's), ``deliver`` (a granted
    delivery of that copy). The next event is a firing or the delivery of a held copy
    (``next_sender``, ``next_seq``).
    """

    cause: Literal["start", "state", "deliver"]
    cause_agent: str | None
    cause_seq: int = Field(ge=0)
    t_next: float | None
    next_kind: Literal["fire", "deliver"] | None = None
    next_sender: str | None = None
    next_seq: int = Field(default=0, ge=0)
    wall: float


class GrantMsg(_Wire):
    """Virtual clock: what agent ``agent`` does at sim time ``t``.

    ``fire``: broadcast as number ``seq``; ``deliver``: apply the held copy (``sender``,
    ``seq``); ``crash``: report and die; ``kill``: the coordinator holds the crash report.
    """

    step: int = Field(ge=0)
    agent: str
    kind: Literal["fire", "deliver", "crash", "kill"] = "fire"
    t: float = Field(ge=0.0)
    seq: int = Field(ge=0)
    sender: str | None = None
    wall: float


class FaultMsg(_Wire):
    """What the fault layer did to one copy at its receiver (the key names the receiver), or
    the receiver's own crash: ``drop``, ``delay`` (held until ``t_apply``), ``stale``, ``crash``."""

    kind: Literal["drop", "delay", "stale", "crash"]
    sender: str | None
    seq: int = Field(ge=0)
    t: float = Field(ge=0.0)  # the copy's stamp, or the crash time
    t_apply: float | None = None
    wall: float


class ControlMsg(_Wire):
    """Start or stop a run (``t_end``: the horizon every agent flows to at stop); ``done``
    releases agents and recorder once the coordinator holds every summary and the report."""

    kind: Literal["start", "stop", "done"]
    t_end: float = Field(gt=0.0)
    wall: float


class SummaryMsg(_Wire):
    """An agent's end-of-run report."""

    pid: int
    broadcasts: int
    trigger_times: list[float]
    final_state: list[float]
    psi: float
    saturated_until: float
    rejected: int
    received: int
    received_from: dict[str, int]
    lateness: list[float]
    max_rss_kb: int  # peak resident memory of the agent process (VmHWM)
    rss_anon_kb: int  # the process's own memory, without shared library pages
    wall: float
    handled: int = 0  # state and clock messages handled, and the CPU time they took
    handler_cpu_s: float = 0.0
    keepalives: int = 0
    crashed: float | None = None  # the crash time of an agent that crashed
    finished_at: float = 0.0
    links: dict[str, dict[str, int]] = Field(default_factory=dict)  # sender -> delivered, dropped, ...
    since_saturation: list[list[float]] = Field(default_factory=list)  # [t, *x, *s] rows


M = TypeVar("M", bound=_Wire)


def encode(msg: _Wire) -> bytes:
    """msgpack of the model's fields (floats travel as IEEE doubles: exact)."""
    out: bytes = msgpack.packb(msg.model_dump(), use_bin_type=True)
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
    data = decode_obj(payload)
    if not isinstance(data, dict):
        raise BadMessage(f"expected a map for {model.__name__}, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or model.__name__
        raise BadMessage(f"{model.__name__}.{where}: {err['msg']}") from None
