"""Fault plans (docs/design.md): what happens to each copy of a broadcast on its way to one neighbour.

A plan is plain data, checked once against the run (agent ids, horizon, clock) and then asked,
copy by copy, for the copy's fate. The rules, which every clock shares:

- The copy of broadcast (sender s, seq q, stamped t) to receiver r is decided by the first link
  rule whose ``from`` holds s, ``to`` holds r and ``window`` [from, until) holds t; no such rule:
  delivered at once. The initial broadcast (seq 1) is set-up and never faulted.
- It is dropped if ``uniform_draw(seed, "drop", s, r, q) < drop``; else its delay is the rule's
  delay drawn at ``uniform_draw(seed, "delay", s, r, q)`` (no delay: delivered at once).
- The draws hash (seed, kind, s, r, q) only: the same plan gives the same fates on every clock,
  in every process, in any order of asking.

Crashes and pauses are carried here as data; acting on them is the clocks' business.
This module is pure (standard library): the shells and the exact clock import it alike; reading
and checking a plan document is :mod:`etswarm.faults.parse`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Literal, NotRequired, TypedDict

# A delay in its YAML form: {constant: S}, {uniform: [A, B]} or {exponential: MEAN}.
DelayDocument = dict[str, float | list[float]]
# One ``agents`` entry: {agent, crash: T} or {agent, pause: [AT, DURATION]}.
AgentFaultDocument = dict[str, str | float | list[float]]
RuleDocument = TypedDict(
    "RuleDocument",
    {
        "from": str | list[str], "to": str | list[str], "drop": NotRequired[float],
        "delay": NotRequired[DelayDocument], "window": NotRequired[list[float]],
    },
)  # fmt: skip


class PlanDocument(TypedDict):
    """A fault plan as plain data (:meth:`FaultPlan.to_dict`): its YAML document, normalised."""

    seed: int
    links: list[RuleDocument]
    agents: list[AgentFaultDocument]

# The largest double below 1: uniform_draw can round up to exactly 1.0 (chance 2**-54), where
# log1p(-u) has no value; the exponential draw uses this instead.
_BELOW_ONE = math.nextafter(1.0, 0.0)

class FaultPlanError(ValueError):
    """A fault plan that cannot be used; the message is ONE line naming the offending item."""

    def __init__(self, message: str) -> None:
        # The CLI prints this verbatim on one line, so fold any newline a caller let through.
        super().__init__(" ".join(message.split()))


def uniform_draw(seed: int, kind: str, sender: str, receiver: str, seq: int) -> float:
    """The plan's uniform number in [0, 1] for one copy: a hash, the same in every process.

    ``kind`` is ``"drop"`` or ``"delay"``, so the two draws of one copy are independent. The
    value is below 1 except with chance 2**-54, where the division rounds up to exactly 1.0.
    """
    digest = hashlib.blake2b(f"{seed}/{kind}/{sender}/{receiver}/{seq}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") / 2**64


@dataclass(frozen=True)
class Delay:
    """A delay distribution in sim seconds.

    ``a`` is the delay (constant), the low bound (uniform) or the mean (exponential); ``b`` is
    the high bound of a uniform delay and unused otherwise.
    """

    kind: Literal["constant", "uniform", "exponential"]
    a: float
    b: float = 0.0

    def draw(self, u: float) -> float:
        """The delay at the uniform number ``u`` in [0, 1) (inverse transform sampling)."""
        if self.kind == "constant":
            return self.a
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        return -self.a * math.log1p(-min(u, _BELOW_ONE))

    def to_dict(self) -> DelayDocument:
        """The YAML form: ``{constant: S}``, ``{uniform: [A, B]}`` or ``{exponential: MEAN}``."""
        if self.kind == "uniform":
            return {"uniform": [self.a, self.b]}
        return {self.kind: self.a}


@dataclass(frozen=True)
class LinkRule:
    """One ``links`` entry: which copies it decides, and what happens to them.

    ``senders`` and ``receivers`` are sets of agent ids, None for ``"*"`` (every agent);
    ``window`` is [from, until) in sim seconds on the copy's stamp, None for always.
    """

    senders: frozenset[str] | None
    receivers: frozenset[str] | None
    drop: float = 0.0
    delay: Delay | None = None
    window: tuple[float, float] | None = None

    def matches(self, sender: str, receiver: str, t: float) -> bool:
        """Whether this rule decides the copy from ``sender`` to ``receiver`` stamped ``t``."""
        if self.senders is not None and sender not in self.senders:
            return False
        if self.receivers is not None and receiver not in self.receivers:
            return False
        return self.window is None or self.window[0] <= t < self.window[1]

    def to_dict(self) -> RuleDocument:
        """The YAML form, normalised: ids as sorted lists, only the keys that say something."""
        out: RuleDocument = {"from": _ids_out(self.senders), "to": _ids_out(self.receivers)}
        if self.drop:
            out["drop"] = self.drop
        if self.delay is not None:
            out["delay"] = self.delay.to_dict()
        if self.window is not None:
            out["window"] = list(self.window)
        return out


@dataclass(frozen=True)
class FaultPlan:
    """A checked fault plan: the link rules in file order, crashes and pauses.

    ``crashes`` holds (agent, sim time) and ``pauses`` (agent, at, duration), both in plan order.
    ``FaultPlan()`` is the empty plan: every copy delivered at once.
    """

    seed: int = 0
    links: tuple[LinkRule, ...] = ()
    crashes: tuple[tuple[str, float], ...] = ()
    pauses: tuple[tuple[str, float, float], ...] = ()

    @property
    def active(self) -> bool:
        """Whether the plan does anything at all (any rule, crash or pause)."""
        return bool(self.links or self.crashes or self.pauses)

    def fate(self, sender: str, receiver: str, seq: int, t: float) -> float | None:
        """None: dropped; 0.0: delivered at once; > 0: the delay in sim seconds.

        For the copy of ``sender``'s broadcast number ``seq``, stamped ``t``, to ``receiver``.
        Called for every copy of every broadcast: hashes are computed only when a rule needs them.
        """
        if seq == 1 or not self.links:
            return 0.0
        for rule in self.links:
            if rule.matches(sender, receiver, t):
                break
        else:
            return 0.0
        drop = rule.drop
        # drop 1.0 needs no draw (and stays a drop in the 2**-54 case where the draw is 1.0).
        if drop >= 1.0 or (drop > 0.0 and uniform_draw(self.seed, "drop", sender, receiver, seq) < drop):
            return None
        delay = rule.delay
        if delay is None:
            return 0.0
        if delay.kind == "constant":
            return delay.a
        return delay.draw(uniform_draw(self.seed, "delay", sender, receiver, seq))

    def to_dict(self) -> PlanDocument:
        """The plan's YAML document, normalised; plain data (JSON and msgpack safe).

        Crash entries come before pause entries; :func:`etswarm.faults.parse.parse_fault_plan` gives
        this plan back.
        """
        agents: list[AgentFaultDocument] = [{"agent": a, "crash": t} for a, t in self.crashes]
        agents += [{"agent": a, "pause": [at, d]} for a, at, d in self.pauses]
        return {"seed": self.seed, "links": [r.to_dict() for r in self.links], "agents": agents}

def _ids_out(ids: frozenset[str] | None) -> str | list[str]:
    return "*" if ids is None else sorted(ids)
