"""The vocabulary of the next-event steps, shared by the agents and the sequencer, and its codec.

Pure: the sequencer (:mod:`coordinator.sequencer`), every agent driver and the exact clock
speak it; only :func:`encode_answer` and :func:`decode_answer` know its wire form.

- An agent's **plan** is its next event: ``Plan(t, kind, sender, seq)``, a firing
  (``EventKind.FIRE``, sender -1, seq 0) or the delivery of a held copy
  (``EventKind.DELIVER``, the sender's rank in agent order, the copy's seq).
- An **answer** is a fresh plan tagged with what it answers: ``Tag(cause, agent, seq)``
  (``Cause.START`` after the initial broadcasts, ``Cause.STATE`` after the broadcast ``seq`` of
  ``agent``, ``Cause.DELIVER`` after the delivery of that copy, ``Cause.CRASH`` after a crash).
- The kinds' values are their tie order at one sim time: crash < delivery < firing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import IntEnum
from typing import NamedTuple

from bus.messages import PlanMsg, encode_plan


class EventKind(IntEnum):
    """What happens at an event, valued in tie order at one sim time (DESIGN section 7)."""

    CRASH = 0
    DELIVER = 1
    FIRE = 2


class Cause(IntEnum):
    """What an answer answers (the sequencer's rule 3)."""

    CRASH = 0
    DELIVER = 1
    START = 10
    STATE = 11


class Plan(NamedTuple):
    """An agent's next event: at sim time ``t``, a firing or the delivery of (sender, seq)."""

    t: float
    kind: EventKind
    sender: int  # the sender's rank for a delivery, -1 for a firing
    seq: int  # the copy's seq for a delivery, 0 for a firing


class Tag(NamedTuple):
    """What an answer answers: ``cause`` of ``agent`` (rank, -1 for none) with ``seq``."""

    cause: Cause
    agent: int
    seq: int


START_TAG = Tag(Cause.START, -1, 0)

_CAUSE_NAMES = {Cause.START: "start", Cause.STATE: "state", Cause.DELIVER: "deliver"}
_CAUSES = {name: cause for cause, name in _CAUSE_NAMES.items()}


def fire_plan(t: float) -> Plan | None:
    """The plan of an agent whose next event is its own firing at ``t`` (None for inf)."""
    return None if t == math.inf else Plan(t, EventKind.FIRE, -1, 0)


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
