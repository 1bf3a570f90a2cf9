"""Safe batches (issue 28; docs/design.md, Safe batches): the virtual clock's rounds give the
sequential sequencer's run bit for bit, the dynamic law's bound is never after a firing, and
without lookahead a round is the one event the sequential sequencer gives."""

from __future__ import annotations

import math
import random
import statistics
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore
from etswarm.bus.plan import Cause, EventKind, Plan, Tag
from etswarm.coordinator.sequencer import Sequencer
from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.faults.parse import parse_fault_plan
from etswarm.topology import Topology, load_topology
from etswarm.topology.initial import initial_states

pytestmark = pytest.mark.pure


def same_run(a: SimulationResult, b: SimulationResult) -> None:
    """Every float of every report, the links and the delayed and stale copies agree."""
    for x, y in zip(a.reports, b.reports, strict=True):
        assert (x.agent, x.trigger_times, x.final_state, x.psi, x.saturated_until, x.crashed) == (
            y.agent, y.trigger_times, y.final_state, y.psi, y.saturated_until, y.crashed)  # fmt: skip
        assert x.since_saturation == y.since_saturation and x.keepalives == y.keepalives
    assert a.links == b.links
    assert sorted(a.delayed_applied) == sorted(b.delayed_applied) and sorted(a.stale) == sorted(b.stale)
    assert sorted((m.agent, m.seq, m.t, m.x_hat) for m in a.broadcasts) == sorted(
        (m.agent, m.seq, m.t, m.x_hat) for m in b.broadcasts)  # fmt: skip


def both(t: Topology, t_end: float, faults: dict[str, Any] | None = None, **kw: Any) -> SimulationResult:
    """The run one event at a time and in rounds; the rounds' result, checked equal."""
    plan = None if faults is None else parse_fault_plan(faults, agents=t.agents, horizon=t_end, clock="exact")
    crashes = () if plan is None else plan.crashes
    x0 = initial_states(t, 0)
    one = simulate(t, x0, t_end, faults=plan, crashes=crashes, **kw)
    rounds = simulate(t, x0, t_end, faults=plan, crashes=crashes, batched=True, **kw)
    same_run(one, rounds)
    assert sum(rounds.rounds) == len(rounds.broadcasts) - t.n + len(rounds.delayed_applied) + len(
        rounds.stale) + len(crashes)  # fmt: skip
    return rounds


PARTITION = {"from": "1", "to": ["2", "3"], "drop": 1.0, "window": [0.3, 0.8]}
NOISE = {"from": "*", "to": "*", "drop": 0.2, "delay": {"uniform": [0.0, 0.01]}}
FAULTS = {"seed": 3, "links": [PARTITION, NOISE], "agents": [{"agent": "7", "crash": 0.5}]}
CASES = [("paper-g1", 6.0, None, None), ("paper-g1-leader", 6.0, None, None),
         ("random-1000", 0.3, None, None), ("random-50", 1.0, FAULTS, None), ("random-50", 1.0, None, 0.05)]


@pytest.mark.parametrize(
    ("name", "t_end", "faults", "keepalive"),
    CASES,
)
def test_rounds_give_the_sequential_run_bit_for_bit(
    name: str, t_end: float, faults: dict[str, Any] | None, keepalive: float | None
) -> None:
    """paper-g1, a leader network, random-1000 to t = 0.3, random-50 under a partition, drops,
    delays and a crash, and with keepalives: every trigger time, state, psi and link alike."""
    r = both(load_topology(name), t_end, faults, max_silence=keepalive)
    if name == "random-1000":  # saturated: the bound sees well ahead
        assert statistics.median(r.rounds) >= 4 and max(r.rounds) >= 10


def test_random_1000_goes_ahead_in_rounds_of_several_events() -> None:
    """The dynamic law's bound gives random-1000 rounds of about five events early on (t < 0.3)."""
    t = load_topology("random-1000", {"horizon": 0.3})
    r = simulate(t, initial_states(t, 0), batched=True)
    assert len(r.rounds) < sum(r.rounds) / 4


# -- the bound -------------------------------------------------------------------------------
def _started(name: str, i: int, x0: list[list[float]]) -> AgentCore:
    t = load_topology(name)
    core = AgentCore(agent_config(t, i))
    core.start(x0[i])
    for j in core.config.neighbours:
        core.receive(0.0, j, 1, x0[t.agents.index(j)])
    core.begin()
    return core


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_no_firing_comes_before_the_bound_whatever_the_neighbours_broadcast(data: st.DataObject) -> None:
    """An agent of random-20 fed copies drawn anywhere its neighbours can reach (each component
    within D per unit time of their last broadcast, at any times, as fast as one step of
    1e-9): its firings never come before the bound it gave at any earlier moment."""
    t = load_topology("random-20")
    x0 = initial_states(t, data.draw(st.integers(0, 2**32)))
    i = data.draw(st.integers(0, t.n - 1))
    core = _started("random-20", i, x0.tolist())
    level = t.protocol.saturation
    last = {j: (0.0, list(x0[t.agents.index(j)])) for j in core.config.neighbours}
    seqs = dict.fromkeys(core.config.neighbours, 1)
    bound, now = core.earliest_fire(), 0.0
    for _ in range(data.draw(st.integers(1, 30))):
        plan = core.next_event_time
        step = data.draw(st.sampled_from([1e-9, 1e-4, 1e-3, 0.01, 0.05]))
        if plan <= now + step:  # it fires before the next copy: the test of the bound
            if plan == math.inf:
                return
            assert plan >= bound
            core.fire(plan)
            now, bound = plan, core.earliest_fire()
            continue
        now += step
        j = data.draw(st.sampled_from(list(core.config.neighbours)))
        stamp, x = last[j]
        reach = level * (now - stamp)
        pulls = [data.draw(st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0])) for _ in x]
        new = [v + p * reach for v, p in zip(x, pulls, strict=True)]  # a state j can have reached
        seqs[j] += 1
        assert core.receive(now, j, seqs[j], new)
        last[j] = (now, new)
        assert now <= core.earliest_fire() <= core.next_event_time
        bound = max(bound, core.earliest_fire())  # both are bounds on the next firing


# -- without lookahead -----------------------------------------------------------------------
RING = [(1, 4), (0, 2), (1, 3), (2, 4), (3, 0)]


class _Answers:
    """A plan for every (agent, tag), the same whoever asks and when (a coarse grid: ties), never
    before the event it answers (an agent's plan is never in its past)."""

    def __init__(self, seed: int, n: int) -> None:
        self.seed, self.n = seed, n

    def get(self, key: tuple[int, Tag], now: float) -> Plan | None:
        rng = random.Random(f"{self.seed}/{key[0]}/{tuple(key[1])}")
        t = now + rng.choice([0.5, 0.5, 1.0])  # a grid of 0.5: ties everywhere, no loop at one t
        kind = rng.choice(["none", "fire", "fire", "deliver"])
        if kind == "none":
            return None
        if kind == "fire":
            return Plan(t, EventKind.FIRE, -1, 0)
        return Plan(t, EventKind.DELIVER, rng.randrange(self.n), rng.randrange(1, 5))


def _drive(seq: Sequencer, answers: _Answers, rounds: bool) -> list[list[Any]]:
    """Run ``seq`` to the end, each answer the one ``answers`` holds for (agent, tag); the events,
    one list per round (one per event when not ``rounds``)."""
    out: list[list[Any]] = []
    for agent, tag in sorted(seq.awaiting.items()):
        assert seq.answer(agent, tag, answers.get((agent, tag), 0.0))
    for _ in range(20_000):
        batch = seq.next_events() if rounds else [e for e in [seq.next_event()] if e is not None]
        if not batch:
            return out
        out.append(batch)
        at = {ev.agent: ev.t for ev in batch}  # each answer's event: its own, or the firing it got
        for ev in batch:
            if ev.kind == EventKind.FIRE:
                fired = (Cause.STATE, ev.agent, ev.seq)
                at.update(dict.fromkeys([j for j, tag in seq.awaiting.items() if tag == fired], ev.t))
        for agent, tag in sorted(seq.awaiting.items()):
            plan = None if tag[0] == Cause.CRASH else answers.get((agent, tag), at[agent])
            assert seq.answer(agent, tag, plan)
    raise AssertionError("more than 20,000 rounds")


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32))
def test_without_bounds_a_round_is_the_earliest_event_and_deliveries_beside_it(seed: int) -> None:
    """A ring of five with no bounds (no lookahead), plans drawn per answer on a coarse grid (ties
    everywhere): every round holds the sequential sequencer's next event, and beside it only
    deliveries due at that same instant (which nothing before a firing can change); the same
    events in all."""
    answers = _Answers(seed, len(RING))
    one = _drive(Sequencer(RING, 2.5, [], max_events=10_000), answers, rounds=False)
    many = _drive(Sequencer(RING, 2.5, [], max_events=10_000), answers, rounds=True)
    for batch in many:
        assert all(ev.t == batch[0].t and ev.kind == EventKind.DELIVER for ev in batch[1:])
    assert sorted(set(ev for b in many for ev in b)) == sorted(set(b[0] for b in one))
    if all(len(b) == 1 for b in many):
        assert many == one
