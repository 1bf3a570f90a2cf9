"""The vocabulary of the next-event steps, shared by the agents and the sequencer, and its codec.

Pure (no wire, no clock): the sequencer (:mod:`etswarm.coordinator.sequencer`), every agent driver and
the exact clock speak it; its wire form is :func:`etswarm.bus.answers.encode_answer` and
:func:`etswarm.bus.answers.decode_answer`, nowhere else.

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
from enum import IntEnum
from typing import Final, NamedTuple


class EventKind(IntEnum):
    """What happens at an event, valued in tie order at one sim time (docs/design.md)."""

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

# The hot path makes a plan per agent per event: skip NamedTuple's __new__ and enum lookups.
_FIRE: Final = EventKind.FIRE
_INF: Final = math.inf
_new_tuple: Final = tuple.__new__


def fire_plan(t: float) -> Plan | None:
    """The plan of an agent whose next event is its own firing at ``t`` (None for inf)."""
    return None if t == _INF else _new_tuple(Plan, (t, _FIRE, -1, 0))
