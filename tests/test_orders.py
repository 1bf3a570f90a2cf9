"""Orders with more than one party: ties in the sequencer with several senders, receivers,
crashes and firers at one instant; the inbox's held copies from several senders; who answers."""

from __future__ import annotations

import itertools

import pytest

from etswarm.bus.plan import Cause, EventKind, Plan, Tag
from etswarm.coordinator.sequencer import Event, Sequencer
from etswarm.faults.inbox import HeldCopy, Inbox

pytestmark = pytest.mark.pure

CRASH, DELIVER, FIRE = EventKind.CRASH, EventKind.DELIVER, EventKind.FIRE
START = Tag(Cause.START, -1, 0)
COMPLETE4 = [tuple(j for j in range(4) if j != i) for i in range(4)]


def _events(seq: Sequencer, plans: dict[int, Plan]) -> list[Event]:
    """Start with ``plans``, give every event; an agent whose event came plans nothing more, the
    others answer with the plan they had (a crash answers its acknowledgement)."""
    for i in range(len(seq.alive)):
        assert seq.answer(i, START, plans.get(i))
    out = []
    while (ev := seq.next_event()) is not None:
        out.append(ev)
        plans.pop(ev.agent, None)
        for j, tag in list(seq.awaiting.items()):
            assert seq.answer(j, tag, plans.get(j))
    return out


def test_deliveries_at_one_instant_go_by_receiver_before_sender() -> None:
    """Receiver 0 holds a copy of 3, receiver 1 one of 0, receiver 2 one of 1: by receiver the order
    is 0, 1, 2; by sender it would be 1, 2, 0."""
    seq = Sequencer(COMPLETE4, 5.0)
    plans = {0: Plan(1.0, DELIVER, 3, 2), 1: Plan(1.0, DELIVER, 0, 7), 2: Plan(1.0, DELIVER, 1, 4)}
    evs = _events(seq, plans)
    assert [(e.agent, e.sender, e.seq) for e in evs] == [(0, 3, 2), (1, 0, 7), (2, 1, 4)]
    assert all(e.kind == DELIVER and e.t == 1.0 for e in evs)


@pytest.mark.parametrize("order", list(itertools.permutations(range(4))))
def test_the_tie_order_does_not_depend_on_the_order_plans_arrive(order: tuple[int, ...]) -> None:
    """Two crashes, two deliveries and two firings at one instant, answered in any order: crashes
    by agent, then deliveries by receiver, then firings by agent; earlier times first regardless."""
    seq = Sequencer([(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2), (), ()], 5.0, crashes=[(1.0, 5), (1.0, 4)])
    plans = {3: Plan(1.0, DELIVER, 1, 3), 1: Plan(1.0, DELIVER, 2, 9), 2: Plan(1.0, FIRE, -1, 0),
             0: Plan(1.0, FIRE, -1, 0)}  # fmt: skip
    for i in order:
        assert seq.answer(i, START, plans[i])
    for i in (4, 5):
        assert seq.answer(i, START, Plan(0.5 + i / 100, FIRE, -1, 0))
    got = []
    while (ev := seq.next_event()) is not None:
        got.append((ev.t, ev.kind, ev.agent))
        plans.pop(ev.agent, None)
        for j, tag in list(seq.awaiting.items()):
            assert seq.answer(j, tag, plans.get(j))
    assert got == [
        (0.54, FIRE, 4), (0.55, FIRE, 5), (1.0, CRASH, 4), (1.0, CRASH, 5), (1.0, DELIVER, 1),
        (1.0, DELIVER, 3), (1.0, FIRE, 0), (1.0, FIRE, 2),
    ]  # fmt: skip


def test_a_delivery_goes_before_a_firing_of_a_lower_agent_at_one_instant() -> None:
    """The kind decides before the agent: agent 3's delivery precedes agent 0's firing."""
    evs = _events(Sequencer(COMPLETE4, 5.0), {0: Plan(2.0, FIRE, -1, 0), 3: Plan(2.0, DELIVER, 1, 5)})
    assert [(e.kind, e.agent) for e in evs] == [(DELIVER, 3), (FIRE, 0)]


def test_a_crash_goes_before_a_delivery_to_a_lower_agent_at_one_instant() -> None:
    """Agent 3 crashes at 2.0 while agent 0 has a delivery at 2.0: the crash is first."""
    seq = Sequencer(COMPLETE4, 5.0, crashes=[(2.0, 3)])
    evs = _events(seq, {0: Plan(2.0, DELIVER, 1, 5)})
    assert [(e.kind, e.agent, e.sender, e.seq) for e in evs] == [(CRASH, 3, -1, 0), (DELIVER, 0, 1, 5)]


def test_who_answers_a_firing_and_with_which_tag() -> None:
    """A firing of i awaits i and each live neighbour, all tagged (STATE, i, its new seq); the seq
    counts each agent's own firings from 2 (1 is the initial broadcast)."""
    seq = Sequencer(COMPLETE4, 5.0, crashes=[(0.5, 2)])
    for i in range(4):
        assert seq.answer(i, START, Plan(1.0 + i / 10, FIRE, -1, 0) if i != 2 else None)
    ev = seq.next_event()
    assert ev == Event(0.5, CRASH, 2, -1, 0)
    assert seq.awaiting == {2: Tag(Cause.CRASH, 2, 0)}
    assert not seq.answer(2, Tag(Cause.CRASH, 2, 1), None)  # not the tag due
    assert seq.answer(2, Tag(Cause.CRASH, 2, 0), None)
    ev = seq.next_event()
    assert ev == Event(1.0, FIRE, 0, -1, 2)
    assert seq.awaiting == {0: Tag(Cause.STATE, 0, 2), 1: Tag(Cause.STATE, 0, 2), 3: Tag(Cause.STATE, 0, 2)}
    assert seq.replanners(0) == (0, 1, 3) and seq.replanners(2) == (2, 0, 1, 3)
    with pytest.raises(RuntimeError, match=r"answers still due from agents \[0, 1, 3\]"):
        seq.next_event()
    for j in (3, 1):
        assert seq.answer(j, Tag(Cause.STATE, 0, 2), Plan(1.0 + j / 10, FIRE, -1, 0))
    assert not seq.answer(1, Tag(Cause.STATE, 0, 2), None)  # answered once only
    assert seq.answer(0, Tag(Cause.STATE, 0, 2), Plan(1.05, FIRE, -1, 0))
    assert seq.next_event() == Event(1.05, FIRE, 0, -1, 3)
    for j in (0, 1, 3):
        assert seq.answer(j, Tag(Cause.STATE, 0, 3), None if j == 0 else Plan(1.0 + j / 10, FIRE, -1, 0))
    assert seq.next_event() == Event(1.1, FIRE, 1, -1, 2)
    assert (seq.events, seq.grants) == (4, 3)


def test_without_crashes_every_neighbour_answers_in_topology_order() -> None:
    """replanners is the agent, then its neighbours in the order given (no crash: all of them)."""
    seq = Sequencer([(2, 1), (0,), (0,)], 1.0)
    assert seq.replanners(0) == (0, 2, 1) and seq.replanners(1) == (1, 0)


def test_a_replaced_plan_is_forgotten() -> None:
    """An answer replaces the agent's plan: the earlier one, still in the heap, never happens."""
    seq = Sequencer(COMPLETE4, 5.0)
    for i in range(4):
        assert seq.answer(i, START, Plan(1.0, FIRE, -1, 0) if i == 1 else Plan(3.0 + i, FIRE, -1, 0))
    assert seq.next_event() == Event(1.0, FIRE, 1, -1, 2)
    for j in (0, 1, 2, 3):  # agent 0 moves its plan from 3.0 to 4.5, agent 2 drops its plan
        new = {0: Plan(4.5, FIRE, -1, 0), 1: None, 2: None, 3: Plan(6.0, FIRE, -1, 0)}[j]
        assert seq.answer(j, Tag(Cause.STATE, 1, 2), new)
    assert seq.next_event() == Event(4.5, FIRE, 0, -1, 2)
    for j in (0, 1, 2, 3):
        assert seq.answer(j, Tag(Cause.STATE, 0, 2), None)
    assert seq.next_event() is None


def test_a_crashed_agent_plans_and_answers_nothing_more() -> None:
    """After its crash an agent's old plan is dead, and it is not awaited by a neighbour's firing."""
    seq = Sequencer(COMPLETE4, 5.0, crashes=[(1.0, 0)])
    _ = [seq.answer(i, START, Plan(2.0 + i, FIRE, -1, 0)) for i in range(4)]
    assert seq.next_event() == Event(1.0, CRASH, 0, -1, 0)
    assert seq.answer(0, Tag(Cause.CRASH, 0, 0), Plan(1.5, FIRE, -1, 0))  # a plan with a crash: ignored
    assert seq.next_event() == Event(3.0, FIRE, 1, -1, 2)
    assert set(seq.awaiting) == {1, 2, 3}
    assert not seq.answer(0, Tag(Cause.STATE, 1, 2), None)


# --- the inbox: held copies from several senders --------------------------------------------------


class _Delays:
    """A plan that delays each copy by a given amount (None: drop)."""

    def __init__(self, delays: dict[tuple[str, int], float | None]) -> None:
        self.delays = delays

    def fate(self, sender: str, receiver: str, seq: int, t: float) -> float | None:
        return self.delays.get((sender, seq), 0.0)


def test_held_copies_leave_by_apply_time_then_sender_rank_then_seq() -> None:
    """Copies from c (rank 0), a (rank 2) and b (rank 1) due at one apply time leave in rank order,
    an earlier apply time first; counts per sender."""
    rank = {"c": 0, "b": 1, "a": 2, "r": 3}
    delays: dict[tuple[str, int], float | None] = {
        ("a", 2): 0.5,
        ("b", 2): 0.25,
        ("c", 2): 0.5,
        ("a", 3): 0.25,
        ("b", 3): None,
        ("c", 3): 0.0,
    }
    inbox = Inbox("r", ["a", "b", "c"], rank, _Delays(delays))
    fates = [inbox.offer(s, q, 1.0 if q == 2 else 1.25, (float(q),)) for q in (2, 3) for s in ("a", "b", "c")]
    assert fates == [0.5, 0.25, 0.5, 0.25, None, 0.0]
    first = inbox.next_delivery()
    assert first == HeldCopy(1.25, 1, 2, "b", 1.0, (2.0,))
    order = []
    while inbox.next_delivery() is not None:
        h = inbox.take()
        order.append((h.t_apply, h.sender, h.seq))
    assert order == [(1.25, "b", 2), (1.5, "c", 2), (1.5, "a", 2), (1.5, "a", 3)]
    counts = {s: (c.dropped, c.delayed, c.stale) for s, c in sorted(inbox.counts.items())}
    assert counts == {"a": (0, 2, 0), "b": (1, 1, 0), "c": (0, 1, 0)}
    inbox.discard_stale("c")
    inbox.discard_stale("c")
    assert inbox.counts["c"].stale == 2 and inbox.counts["c"].delayed == 1


def test_a_copy_applied_at_once_is_not_counted_by_the_fault_layer() -> None:
    """A zero delay is 'apply now': nothing is held and the link has no fault count."""
    inbox = Inbox("r", ["a"], {"a": 0, "r": 1}, _Delays({}))
    assert inbox.offer("a", 2, 0.5, (1.0,)) == 0.0
    assert inbox.next_delivery() is None and inbox.counts == {}
