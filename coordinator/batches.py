"""Safe batches: every event the sequencer holds that no other event can precede and change
(issue 28; the proof is docs/design.md, Safe batches). Pure; compiled with the kernel.

Each live agent k has a plan ``(t, kind)`` (its next event: a firing or a held delivery) and a
bound ``B_k`` from its last answer: no firing of k before it, whatever its neighbours broadcast
(the law's lookahead, :mod:`etswarm.agents.lookahead`; ``t_ref`` for a law without one).

1. **When each agent can fire next.** ``L_k`` is the greatest solution of
   ``L_k = min(F_k, max(B_k, min(D_k, min over live neighbours m of L_m)))``, with ``F_k`` its
   plan's time if the plan is a firing (else inf) and ``D_k`` its plan's time if it is a
   delivery (else inf): k fires as planned unless an input reaches it first (a neighbour's
   firing, or its own delivery), and after an input at s it fires no earlier than
   ``max(B_k, s)``. Computed by Dijkstra in increasing L. No firing of k comes before ``L_k``.
2. **Final events.** Events order by ``(t, kind, agent)`` (crash < delivery < firing). The plan
   ``e = (t, kind, j)`` is final when j's crash is not due by t, every live neighbour m of j has
   ``(L_m, FIRE, m) > e`` (nothing reaches j before e) and, for a firing, every live neighbour m
   (a receiver of the copy) has its own plan after e, its crash not due by t, and every other
   live neighbour k of m has ``L_k > t`` (m receives this one copy alone, in order). A crash
   at ``t_c`` is final when the crashes before it in the list are, its agent's plan is not
   before ``t_c`` and every live neighbour has ``L_m >= t_c``.
3. The sequencer's next event (the earliest) is always final: with no lookahead the batch is
   that one event, as the sequential clock has it.
4. Rule 2 leaves every agent at most one thing to do in a round: its own event, or one copy.
"""

from __future__ import annotations

import heapq
import math
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from etswarm.coordinator.sequencer import Sequencer

_INF: Final = math.inf
_FIRE: Final = 2  # EventKind.FIRE, as the sequencer's arrays hold kinds
_CRASH: Final = 0
_nextafter: Final = math.nextafter


def earliest_plans(s: Sequencer, count: int) -> list[int]:
    """The agents of the ``count`` earliest plans, in the sequencer's order (from its heap, which
    is left as it is)."""
    heap, times, kinds = s._heap, s._t, s._kind
    out: list[int] = []
    if not heap:
        return out
    front: list[tuple[float, int, int, int]] = [(times[heap[0]], kinds[heap[0]], heap[0], 0)]
    size = len(heap)
    while front and len(out) < count:
        _, _, agent, at = heapq.heappop(front)
        out.append(agent)
        for child in (2 * at + 1, 2 * at + 2):
            if child < size:
                a = heap[child]
                heapq.heappush(front, (times[a], kinds[a], a, child))
    return out


def earliest_firings(
    s: Sequencer, sources: list[int], t_max: float, budget: int
) -> tuple[dict[int, float], float]:
    """``L_k`` of the agents with the smallest ``L_k``, at most ``t_max`` (rule 1), by Dijkstra from
    ``sources`` (every agent whose own ``min(F_k, max(B_k, D_k))`` may be at most ``t_max``: those
    with a plan there), and a floor: every agent missing has ``L_k`` at least the floor. A value
    at most ``t_max`` comes from a chain of such values (``max(B_k, L_m) >= L_m``), so stopping
    there loses none; past ``budget`` agents Dijkstra stops (where the bounds give no lookahead
    the values flood the whole network), and the floor is the value it stopped at. A round so
    costs what its neighbourhood does, not n."""
    alive, neighbours = s.alive, s._neighbours
    tentative: dict[int, float] = {}
    heap: list[tuple[float, int]] = []
    for k in sources:
        v = _own(s, k)
        if v <= t_max and v < tentative.get(k, _INF):
            tentative[k] = v
            heap.append((v, k))
    heapq.heapify(heap)
    done: dict[int, float] = {}
    while heap:
        v, m = heapq.heappop(heap)
        if m in done or v != tentative[m]:
            continue
        if len(done) >= budget:
            return done, v  # every agent not done has L >= v
        done[m] = v
        for k in neighbours[m]:
            if k in done or not alive[k]:
                continue
            fire_at, deliver_at = _plan_times(s, k)
            cand = min(fire_at, max(s.bounds[k], min(deliver_at, v)))
            if cand <= t_max and cand < tentative.get(k, _own(s, k)):
                tentative[k] = cand
                heapq.heappush(heap, (cand, k))
    return done, _nextafter(t_max, _INF)  # every agent not done has L > t_max


def _plan_times(s: Sequencer, k: int) -> tuple[float, float]:
    """(F_k, D_k): agent k's plan time if its plan is a firing, if it is a delivery (else inf)."""
    if s._slot[k] < 0:
        return _INF, _INF
    if s._kind[k] == _FIRE:
        return s._t[k], _INF
    return _INF, s._t[k]


def _own(s: Sequencer, k: int) -> float:
    """``min(F_k, max(B_k, D_k))``: agent k's L before any neighbour's (inf for a dead one)."""
    if not s.alive[k]:
        return _INF
    fire_at, deliver_at = _plan_times(s, k)
    return min(fire_at, max(s.bounds[k], deliver_at))


class Lows:
    """What a round knows of the L values: exact for the agents ``done``, ``floor`` a lower bound
    for every other (compared as if it were their value: the safe side)."""

    __slots__ = ("done", "floor")

    def __init__(self, done: dict[int, float], floor: float) -> None:
        self.done, self.floor = done, floor

    def of(self, k: int) -> float:
        return self.done.get(k, self.floor)


def _before(ta: float, ka: int, a: int, tb: float, kb: int, b: int) -> bool:
    """Whether event (ta, ka, a) comes before (tb, kb, b) in the sequencer's order."""
    if ta != tb:
        return ta < tb
    if ka != kb:
        return ka < kb
    return a < b


def plan_is_final(s: Sequencer, j: int, low: Lows, crash_at: dict[int, float]) -> bool:
    """Rule 2 for agent j's plan."""
    t, kind = s._t[j], s._kind[j]
    if crash_at.get(j, _INF) <= t:
        return False
    alive, neighbours, slot = s.alive, s._neighbours, s._slot
    for m in neighbours[j]:
        if not alive[m]:
            continue
        if _before(low.of(m), _FIRE, m, t, kind, j):  # m may fire first (or at t, before j)
            return False
        if kind != _FIRE:
            continue
        if crash_at.get(m, _INF) <= t or (slot[m] >= 0 and _before(s._t[m], s._kind[m], m, t, kind, j)):
            return False
        for k in neighbours[m]:
            if k != j and alive[k] and low.of(k) <= t:
                return False
    return True


def final_crashes(s: Sequencer, low: Lows, t_max: float) -> int:
    """How many of the pending crashes, from the first on, are final (rule 2), among those at
    most ``t_max`` (up to where ``low`` is exact)."""
    count = 0
    crashes, alive, neighbours, slot = s._crashes, s.alive, s._neighbours, s._slot
    for i in range(s._next_crash, len(crashes)):
        t, j = crashes[i]
        if t > t_max:
            break
        if alive[j]:
            if slot[j] >= 0 and s._t[j] < t:
                break
            if any([alive[m] and low.of(m) < t for m in neighbours[j]]):
                break
        count += 1
    return count


def final_plans(
    s: Sequencer, candidates: list[int], first: int, low: Lows, crashing: list[int]
) -> list[int]:
    """The agents among ``candidates`` whose plans are final (rule 2), ``first`` (the earliest
    event's agent when it is a plan, else -1) included whatever rule 2 says (rule 3), and none
    of ``crashing`` (the crashes of the batch); no agent twice, none touched twice (rule 4)."""
    crash_at: dict[int, float] = {}
    for i in range(s._next_crash, len(s._crashes)):
        t, j = s._crashes[i]
        crash_at[j] = min(crash_at.get(j, _INF), t)
    out = [first] if first >= 0 else []
    touched: set[int] = set(crashing)
    if first >= 0:
        _touch(s, first, touched)
    for j in candidates:
        if j == first or not plan_is_final(s, j, low, crash_at):
            continue
        if _touches_free(s, j, touched):
            _touch(s, j, touched)
            out.append(j)
    return out


def _touch(s: Sequencer, j: int, touched: set[int]) -> None:
    touched.add(j)
    if s._kind[j] == _FIRE:
        for m in s._neighbours[j]:
            if s.alive[m]:
                touched.add(m)


def _touches_free(s: Sequencer, j: int, touched: set[int]) -> bool:
    """Whether j's event touches no agent another event of the batch touches (rule 4 holds by
    rule 2; kept as a guard)."""
    if j in touched:
        return False
    if s._kind[j] == _FIRE:
        return not any([s.alive[m] and m in touched for m in s._neighbours[j]])
    return True
