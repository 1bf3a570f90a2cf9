"""The plan's codec: :mod:`etswarm.bus.plan`'s vocabulary on the wire, by id where the plan has ranks.

An agent's answer (:func:`encode_answer`) is a ``PlanMsg`` of :mod:`etswarm.bus.wire`; the coordinator
reads it back into a tag and a plan by rank (:func:`decode_answer`). Compiled with the kernel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

from etswarm.bus.plan import Cause, EventKind, Plan, Tag
from etswarm.bus.wire import Answer, encode_plan

# A tag and a plan are made per answer: tuple.__new__ skips NamedTuple's __new__, a Python frame.
_new_tuple: Final = tuple.__new__
_CAUSE_NAMES = {Cause.START: "start", Cause.STATE: "state", Cause.DELIVER: "deliver"}
_CAUSES = {name: cause for cause, name in _CAUSE_NAMES.items()}
_NO_BOUND: Final = -math.inf
_isfinite: Final = math.isfinite


def encode_answer(
    cause: Cause, cause_agent: str | None, cause_seq: int, plan: Plan | None,
    sender_of: Mapping[int, str], wall: float, bound: float = _NO_BOUND,
) -> bytes:  # fmt: skip
    """An agent's answer on its ``plan`` key: ``plan`` tagged with what it answers, by id, and
    the agent's bound on its next firing (a non-finite one is sent as none).

    ``sender_of`` gives the id of a delivery's sender from its rank.
    """
    name = _CAUSE_NAMES[cause]
    t_bound = bound if _isfinite(bound) else None
    if plan is None:
        return encode_plan(name, cause_agent, cause_seq, None, None, None, 0, wall, t_bound)
    if plan.kind == EventKind.DELIVER:
        sender = sender_of[plan.sender]
        return encode_plan(name, cause_agent, cause_seq, plan.t, "deliver", sender, plan.seq, wall, t_bound)
    return encode_plan(name, cause_agent, cause_seq, plan.t, "fire", None, 0, wall, t_bound)


def bound_of(msg: Answer) -> float:
    """The bound an answer carries (``-inf``: none, as the sequencer takes it)."""
    return _NO_BOUND if msg.t_bound is None else msg.t_bound


def decode_answer(msg: Answer, index: Mapping[str, int]) -> tuple[Tag, Plan | None] | None:
    """The tag and plan of a decoded answer, by rank (``index``: id -> rank); None if it names
    an agent the run does not have."""
    if msg.cause_agent is None:
        who = -1
    else:
        known = index.get(msg.cause_agent)
        if known is None:
            return None
        who = known
    tag = _new_tuple(Tag, (_CAUSES[msg.cause], who, msg.cause_seq))
    if msg.t_next is None:
        return tag, None
    if msg.next_kind == "deliver":
        sender = index.get(msg.next_sender or "")
        if sender is None:
            return None
        return tag, _new_tuple(Plan, (msg.t_next, EventKind.DELIVER, sender, msg.next_seq))
    return tag, _new_tuple(Plan, (msg.t_next, EventKind.FIRE, -1, 0))
