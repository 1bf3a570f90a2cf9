"""The sequencer's rules (DESIGN sections 4 and 7) and the virtual driver's answer to a dropped copy."""

from __future__ import annotations

import threading
from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore
from etswarm.agents.driver import DriverContext
from etswarm.agents.runtime import AgentRuntime
from etswarm.agents.virtual import VirtualAgent
from etswarm.bus.clock import ManualClock
from etswarm.bus.keys import RunKeys
from etswarm.bus.plan import Cause, EventKind, Tag
from etswarm.bus.wire import Control, State
from etswarm.coordinator.sequencer import Sequencer
from etswarm.faults.parse import parse_fault_plan
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.strategies import sequencer_plans

pytestmark = pytest.mark.pure

CRASH, DELIVER, FIRE = EventKind.CRASH, EventKind.DELIVER, EventKind.FIRE
START, STATE = Cause.START, Cause.STATE

LINE = [(1,), (0, 2), (1,)]  # agents 0 - 1 - 2


def _started(seq: Sequencer, plans: dict[int, Any]) -> None:
    for i in range(3):
        assert seq.answer(i, (START, -1, 0), plans.get(i))


def test_ties_go_crashes_then_deliveries_then_firings() -> None:
    """At one sim time: the crash first, then deliveries by receiver, then firings by agent."""
    seq = Sequencer(LINE, 10.0, crashes=[(1.0, 2)])
    _started(seq, {0: (1.0, FIRE, -1, 0), 1: (1.0, DELIVER, 0, 3)})
    ev = seq.next_event()
    assert ev is not None and (ev.kind, ev.agent) == (CRASH, 2)
    assert seq.answer(2, Tag(Cause.CRASH, 2, 0), None)
    ev = seq.next_event()
    assert ev is not None and (ev.kind, ev.agent, ev.sender, ev.seq) == (DELIVER, 1, 0, 3)
    assert seq.answer(1, Tag(Cause.DELIVER, 0, 3), None)
    ev = seq.next_event()
    assert ev is not None and (ev.kind, ev.agent, ev.seq) == (FIRE, 0, 2)
    assert seq.awaiting == {0: (STATE, 0, 2), 1: (STATE, 0, 2)}  # the crashed agent answers nothing


TRIANGLE = [(1, 2), (0, 2), (0, 1)]


def test_deliveries_at_one_time_go_by_receiver_then_sender_then_seq() -> None:
    """Three receivers, each with a delivery from a different sender due at the same instant:
    receiver 0 (from 2), receiver 1 (from 0), receiver 2 (from 1). By receiver the order is 0, 1, 2;
    by sender it would be 1, 2, 0. (An agent holds one plan at a time, so two deliveries to one
    receiver never tie: the sender and the seq order only a receiver's own plans over time.)"""
    seq = Sequencer(TRIANGLE, 10.0)
    plans: dict[int, Any] = {1: (0.5, DELIVER, 0, 4), 2: (0.5, DELIVER, 1, 1), 0: (0.5, DELIVER, 2, 9)}
    _started(seq, plans)
    order = []
    while (ev := seq.next_event()) is not None:
        order.append((ev.agent, ev.sender, ev.seq))
        assert seq.answer(ev.agent, Tag(Cause.DELIVER, ev.sender, ev.seq), None)
    assert order == [(0, 2, 9), (1, 0, 4), (2, 1, 1)]


def test_an_answer_with_another_tag_is_refused() -> None:
    """A plan answering another step (stale or forged) does not count as the one due."""
    seq = Sequencer(LINE, 10.0)
    _started(seq, {0: (1.0, FIRE, -1, 0)})
    seq.next_event()
    assert not seq.answer(1, (STATE, 0, 7), (2.0, FIRE, -1, 0))
    assert seq.answer(1, (STATE, 0, 2), (2.0, FIRE, -1, 0))


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(1, 6))
def test_each_event_is_the_earliest_live_plan_or_crash(data: st.DataObject, n: int) -> None:
    """Against a list of every live plan and crash: each event is its minimum by (t, kind,
    agent, sender, seq), crashes before plans at one t, nothing past the horizon, dead agents
    never again; ``events`` counts the events given, not the plans replaced."""
    neighbours = [tuple(j for j in (i - 1, i + 1) if 0 <= j < n) for i in range(n)]  # a line
    crashes = data.draw(
        st.lists(st.tuples(st.sampled_from([0.5, 1.0, 2.0, 3.0]), st.integers(0, n - 1)), max_size=3)
    )
    seq = Sequencer(neighbours, 2.5, crashes=crashes)
    plans: dict[int, tuple[float, int, int, int]] = {}
    pending = sorted((t, i) for t, i in crashes if t <= 2.5)
    alive = [True] * n

    def answer_all() -> None:
        for agent, tag in sorted(seq.awaiting.items()):
            plan = data.draw(sequencer_plans(n))
            assert seq.answer(
                agent, tag, None if plan is None else (plan[0], EventKind(plan[1]), plan[2], plan[3])
            )
            plans.pop(agent, None)
            if tag[0] == Cause.CRASH:
                alive[agent] = False
            elif plan is not None and plan[0] <= 2.5:
                plans[agent] = plan

    answer_all()
    for events in range(1, 41):
        live_crashes = [(t, 0, i, -1, 0) for t, i in pending if alive[i]]
        candidates = live_crashes + [(p[0], p[1], i, p[2], p[3]) for i, p in plans.items()]
        ev = seq.next_event()
        if not candidates:
            assert ev is None
            return
        want = min(candidates)
        assert ev is not None and (ev.t, int(ev.kind), ev.agent, ev.sender) == want[:4]
        if ev.kind == DELIVER:  # a firing's seq is its new broadcast number, not the plan's
            assert ev.seq == want[4]
        assert seq.events == events
        if want[1] == 0:
            pending.remove((want[0], want[2]))  # a second crash of it is skipped: it is dead
        plans.pop(ev.agent, None)
        answer_all()


class _Recording:
    def __init__(self) -> None:
        self.sent: list[tuple[str, dict[str, Any]]] = []

    def publish(self, key: str, payload: bytes) -> None:
        self.sent.append((key, msgpack.unpackb(payload)))


def test_a_dropped_copy_is_still_answered_with_a_plan() -> None:
    """Virtual clock: a neighbour whose copy the plan drops re-publishes its plan, tagged with
    that broadcast, so the step it belongs to never waits for it."""
    t = load_topology("paper-g1")
    plan = parse_fault_plan({"links": [{"from": "1", "to": "2", "drop": 1.0}]}, agents=t.agents,
                            horizon=t.horizon, clock="virtual")  # fmt: skip
    core = AgentCore(agent_config(t, 1))
    runtime = AgentRuntime(core, {a: i for i, a in enumerate(t.agents)}, plan)
    bus = _Recording()
    ctx = DriverContext(
        bus, RunKeys("r"), runtime, ManualClock(), threading.Lock(), lambda why: None, lambda r: None,
        lambda: None,
    )  # type: ignore[arg-type]  # fmt: skip
    driver = VirtualAgent(ctx)
    x0 = initial_states(t, 0)
    driver.start(list(x0[1]), Control(kind="start", t_end=1.0, wall=0.0, t0=None, speed=1.0))
    for j in core.config.neighbours:
        driver.on_state(j, State(seq=1, t=0.0, x_hat=list(x0[t.index(j)]), wall=0.0))
    bus.sent.clear()
    driver.on_state("1", State(seq=2, t=0.0, x_hat=[0.1, 0.2, 0.3], wall=0.0))
    plans = [m for k, m in bus.sent if k.endswith("/plan")]
    assert [(p["cause"], p["cause_agent"], p["cause_seq"]) for p in plans] == [("state", "1", 2)]
    assert [m["kind"] for k, m in bus.sent if k.endswith("/fault")] == ["drop"]
    assert runtime.link_counts()["1"] == {"delivered": 1, "dropped": 1, "delayed": 0, "stale": 0}
