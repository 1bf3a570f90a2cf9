"""What happens exactly at the edges: a stamp at t_end, F(0) = 0, a crossing at the horizon, a
keepalive at the horizon, saturation at the horizon, the event budget, the theta bound."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from etswarm.agents.acceptance import refuse_state, state_acceptable
from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore
from etswarm.agents.law import Interval, _crossing, _settle, first_crossing, trigger_time
from etswarm.bus.plan import Cause, EventKind, Tag
from etswarm.coordinator.sequencer import EventBudgetExceeded, Sequencer
from etswarm.topology import TopologyError
from etswarm.topology.load import topology_from_document
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure

FIRE, DELIVER, CRASH = EventKind.FIRE, EventKind.DELIVER, EventKind.CRASH
START = Tag(Cause.START, -1, 0)

# --- the acceptance rule ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("seq", "x_hat", "kwargs", "why"),
    [
        (2, [0.0, 0.0], {"dimension": 3, "last_seq": 1}, "x_hat has 2 entries, the network has d = 3"),
        (2, [0.0, math.nan], {"dimension": 2, "last_seq": 1}, "x_hat is not finite"),
        (2, [math.inf], {"dimension": None, "last_seq": 1}, "x_hat is not finite"),
        (1, [0.0], {"dimension": 1, "last_seq": 1}, "seq 1 not above the last seen, 1"),
        (0, [0.0], {"dimension": 1, "last_seq": 1}, "seq 0 not above the last seen, 1"),
        (2, [0.0], {"dimension": 1, "last_seq": 1, "t": 2.5, "t_end": 2.0},
         "sim time 2.5 outside [-inf, 2.0]"),
        (2, [0.0], {"dimension": 1, "last_seq": 1, "t": 0.5, "not_before": 1.0, "t_end": 2.0},
         "sim time 0.5 outside [1.0, 2.0]"),
    ],
)  # fmt: skip
def test_each_refusal_says_exactly_why(seq: int, x_hat: list[float], kwargs: dict, why: str) -> None:
    """The reason is the exact sentence (the recorder writes it on the rejected channel)."""
    assert refuse_state(seq, x_hat, **kwargs) == why


@pytest.mark.parametrize(
    ("seq", "t", "accepted"),
    [
        (2, 2.0, True),  # a stamp equal to t_end is inside [not_before, t_end]
        (2, 1.0, True),  # ... and one equal to not_before
        (2, math.nextafter(2.0, math.inf), False),
        (2, math.nextafter(1.0, -math.inf), False),
        (4, 1.5, True),  # any seq above the last one, not only the next
        (3, 1.5, True),
        (2, None, True),  # no stamp: no time check
    ],
)
def test_the_acceptance_window_is_closed_at_both_ends(seq: int, t: float | None, accepted: bool) -> None:
    """[not_before, t_end] is closed: stamps equal to either end are taken, the next float out is not."""
    why = refuse_state(seq, [0.0, 1.0], dimension=2, last_seq=1, t=t, not_before=1.0, t_end=2.0)
    assert (why is None) is accepted, why


def test_any_length_is_taken_without_a_dimension() -> None:
    """dimension None (the recorder before it knows d): only finiteness and seq are checked."""
    assert refuse_state(1, [0.0] * 7, dimension=None, last_seq=0) is None
    assert refuse_state(1, [], dimension=None, last_seq=0) is None


@given(
    seq=st.integers(-3, 6),
    x_hat=st.lists(st.floats(width=64), max_size=5).map(tuple),
    dimension=st.integers(0, 4),
    last_seq=st.integers(-3, 6),
)
def test_the_cores_quick_test_is_the_acceptance_rule(
    seq: int, x_hat: tuple[float, ...], dimension: int, last_seq: int
) -> None:
    """state_acceptable (the core's test of each copy) takes exactly what refuse_state takes."""
    why = refuse_state(seq, x_hat, dimension=dimension, last_seq=last_seq)
    assert state_acceptable(seq, x_hat, dimension, last_seq) is (why is None)


# --- the law at F(0) = 0 and at the horizon -----------------------------------------------------


def _zero_at_start(a: float = 0.0, b: float = 0.0) -> Interval:
    """F(0) = theta (varpi c - g) - psi0 = 0.5 (4 - 0) - 2 = 0 exactly, and F'(0) > 0 (at rest,
    a = b = 0: F(tau) = 6 (1 - e^-tau) in exact arithmetic)."""
    iv = Interval(a=a, b=b, c=1.0, g=0.0, psi0=2.0, gain=4.0, theta=0.5, beta=1.0, delta=1.0)
    assert iv.trigger(0.0) == 0.0
    return iv


def test_f_zero_at_the_start_is_not_a_crossing() -> None:
    """F(0) = 0 is not F > 0: the event is the first float after t_ref where F is positive (here F
    starts convex, F'(0) = 8 > 0, F''(0) = 2)."""
    iv = _zero_at_start(a=1.0, b=1.0)
    assert iv.at_zero() == (0.0, 8.0, 2.0)
    tau = first_crossing(iv, 1.0)
    assert tau is not None and tau > 0.0
    assert iv.trigger(tau) > 0.0 and iv.trigger(math.nextafter(tau, 0.0)) <= 0.0
    t = trigger_time(iv, 1.0, 2.0)
    assert t is not None and t > 1.0
    assert iv.trigger(t - 1.0) > 0.0 and iv.trigger(math.nextafter(t, 0.0) - 1.0) <= 0.0


def test_f_zero_at_a_concave_start_is_not_a_crossing_either() -> None:
    """The same with F''(0) = -6 < 0 (at rest, s = 0): the event is still after t_ref."""
    iv = _zero_at_start()
    assert iv.at_zero() == (0.0, 6.0, -6.0)
    t = trigger_time(iv, 1.0, 2.0)
    assert t is not None and t > 1.0 and iv.trigger(t - 1.0) > 0.0
    tau = first_crossing(iv, 1.0)  # the relative form agrees: after 0, the first float with F > 0
    assert tau is not None and tau > 0.0
    assert iv.trigger(tau) > 0.0 and iv.trigger(math.nextafter(tau, 0.0)) <= 0.0


def test_f_positive_at_the_start_fires_at_t_ref_even_with_no_time_left() -> None:
    """F(0) > 0 gives t_ref itself, also when t_ref is the horizon (a neighbour's copy at t_end)."""
    iv = Interval(a=0.0, b=0.0, c=1.0, g=0.0, psi0=1.0, gain=4.0, theta=0.5, beta=1.0, delta=1.0)
    assert trigger_time(iv, 3.0, 3.0) == 3.0
    assert first_crossing(iv, 0.0) == 0.0


def test_no_time_left_and_f_not_positive_is_no_event() -> None:
    """At t_ref = t_end with F(0) <= 0 nothing is searched and nothing found."""
    assert trigger_time(_zero_at_start(), 3.0, 3.0) is None
    assert first_crossing(_zero_at_start(), 0.0) is None


def _moving() -> Interval:
    """Just after a broadcast (e = 0) with a constant input: F crosses once, near tau = 0.29."""
    return Interval(a=0.61, b=0.0, c=0.0, g=0.37, psi0=0.5, gain=6624.36, theta=0.5, beta=1.0, delta=1.0)


@pytest.mark.parametrize("t_ref", [0.0, 1.25, 5.0])
def test_a_crossing_exactly_at_the_horizon_is_an_event_and_one_float_later_is_not(t_ref: float) -> None:
    """The horizon is inclusive: t_end equal to the event time keeps it, the float below loses it."""
    iv = _moving()
    t = trigger_time(iv, t_ref, t_ref + 3.0)
    assert t is not None and t_ref < t < t_ref + 3.0
    assert trigger_time(iv, t_ref, t) == t
    assert trigger_time(iv, t_ref, math.nextafter(t, -math.inf)) is None
    tau = first_crossing(iv, 3.0)
    assert tau is not None
    assert first_crossing(iv, tau) == tau
    assert first_crossing(iv, math.nextafter(tau, 0.0)) is None


def _tangent(lift: float) -> tuple[Interval, float]:
    """An interval whose F has an interior hump at tau* ~ 2.33 that touches zero (psi0 = psi0*),
    with psi0 = psi0* (1 + lift). e0 = 3 s gives F'(0) > 0 > F''(0) (tests/strategies.py)."""
    s, lam = (0.3, 0.2, 0.4), 3.0
    a, b, c = sum(v * v for v in s), -2.0 * lam * sum(v * v for v in s), lam * lam * sum(v * v for v in s)
    base = Interval(a, b, c, 0.0, 0.0, 0.5 / a, 0.5, 1.0, 1.0)
    # F(tau; psi0) = F(tau; 0) - psi0 e^-tau: the touch is the local maximum of G = F(.; 0) e^tau.
    lo, hi = 2.0, 2.7
    for _ in range(200):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        lo, hi = (m1, hi) if base.trigger(m1) * math.exp(m1) < base.trigger(m2) * math.exp(m2) else (lo, m2)
    t_star = 0.5 * (lo + hi)
    psi_star = base.trigger(t_star) * math.exp(t_star)
    return Interval(a, b, c, 0.0, psi_star * (1 + lift), base.gain, 0.5, 1.0, 1.0), t_star


def test_a_tangency_just_before_the_horizon_is_no_event() -> None:
    """F touching zero from below (1e-12 below) just inside the horizon is not a crossing; far past
    it F crosses for good, at 3.27; F lifted 1e-9 above zero crosses at the hump instead."""
    iv, t_star = _tangent(1e-12)
    assert iv.trigger(0.0) < 0.0 and -1e-11 < iv.trigger(t_star) <= 0.0
    for t_ref in (0.0, 2.0):
        assert trigger_time(iv, t_ref, t_ref + t_star + 1e-9) is None
        assert trigger_time(iv, t_ref, t_ref + t_star + 1e-3) is None
    assert first_crossing(iv, t_star + 1e-9) is None
    late = first_crossing(iv, 20.0)
    assert late is not None and 3.2 < late < 3.3
    above, _ = _tangent(-1e-9)
    tau = first_crossing(above, t_star + 1e-9)
    assert tau is not None and abs(tau - t_star) < 1e-3 and above.trigger(tau) > 0.0


def test_a_tangency_within_rounding_is_no_event_and_never_one_past_the_horizon() -> None:
    """F lifted to touch zero within rounding (psi0 = psi0* (1 - 1.6e-15)): the search's estimate
    says "crossing", but no float before the horizon has F > 0, so settling walks past t_end; the
    answer is None, never a time after the horizon."""
    iv, t_star = _tangent(-1.6e-15)
    for horizon in (t_star + 1e-4, t_star * 1.001):
        tau = _crossing(iv, horizon)
        assert tau is not None and _settle(iv, 0.0, tau, horizon) > horizon  # the case at hand
        assert first_crossing(iv, horizon) is None
        for t_ref in (0.0, 1.0):
            assert trigger_time(iv, t_ref, t_ref + horizon) is None


# --- the core at the horizon ---------------------------------------------------------------------

PAIR = {
    "name": "pair",
    "dimension": 2,
    "agents": ["a", "b"],
    "edges": [{"between": ["a", "b"], "weight": [[2.0, 0.5], [0.5, 3.0]]}],
    "protocol": {"saturation": 0.5, "rho": 0.9, "delta": 1.0, "beta": 1.0, "theta": 0.5, "psi0": 0.5},
    "horizon": 1.0,
}


def _at_rest(max_silence: float | None, t_end: float = 1.0) -> AgentCore:
    """Agent a of a pair in consensus (both at the same x): it never triggers by the law."""
    t = topology_from_document({**PAIR, "horizon": t_end}, "pair")
    core = AgentCore(agent_config(t, 0), max_silence=max_silence)
    core.start([0.25, -0.5])
    assert core.receive(0.0, "b", 1, [0.25, -0.5])
    core.begin()
    return core


def test_a_keepalive_due_exactly_at_the_horizon_is_planned_and_counted() -> None:
    """max_silence 0.5 on a horizon of 1.0: keepalives at 0.5 and at 1.0 itself (inclusive)."""
    core = _at_rest(0.5)
    assert core.next_event_time_of_law() == math.inf
    fired = []
    while (t := core.next_event_time) != math.inf:
        fired.append(t)
        core.fire(t)
    assert fired == [0.5, 1.0]
    report = core.finish(1.0)
    assert (report.broadcasts, report.keepalives, report.trigger_times) == (3, 2, [0.0, 0.5, 1.0])


def test_a_keepalive_past_the_horizon_is_not_planned() -> None:
    """max_silence 0.6 on a horizon of 1.0: one keepalive at 0.6, none at 1.2."""
    core = _at_rest(0.6)
    assert core.next_event_time == 0.6
    core.fire(0.6)
    assert core.next_event_time == math.inf
    assert core.finish(1.0).keepalives == 1


def test_a_keepalive_at_the_law_trigger_instant_is_a_trigger() -> None:
    """A firing due by the law at the very instant the keepalive is due counts as a trigger."""
    t = topology_from_document(PAIR, "pair")
    core = AgentCore(agent_config(t, 0))
    core.start([0.9, -0.2])
    core.receive(0.0, "b", 1, [0.1, 0.7])
    core.begin()
    t_law = core.next_event_time
    assert 0.0 < t_law < 1.0
    keeper = AgentCore(agent_config(t, 0), max_silence=t_law)  # the keepalive lands on t_law exactly
    keeper.start([0.9, -0.2])
    keeper.receive(0.0, "b", 1, [0.1, 0.7])
    keeper.begin()
    assert keeper.next_event_time == keeper.next_event_time_of_law() == t_law
    keeper.fire(t_law)
    assert keeper.keepalives == 0
    early = AgentCore(agent_config(t, 0), max_silence=math.nextafter(t_law, 0.0))
    early.start([0.9, -0.2])
    early.receive(0.0, "b", 1, [0.1, 0.7])
    early.begin()
    early.fire(early.next_event_time)
    assert early.keepalives == 1


def test_an_input_still_saturated_at_the_horizon_ends_its_saturation_there() -> None:
    """Far apart the input saturates and stays saturated: saturated_until is exactly t_end."""
    t = topology_from_document({**PAIR, "horizon": 0.125}, "pair")
    core = AgentCore(agent_config(t, 0))
    core.start([5.0, 5.0])
    core.receive(0.0, "b", 1, [-5.0, -5.0])
    core.begin()
    assert all(abs(u) > 0.5 for u in core.u_hat)
    while (tn := core.next_event_time) != math.inf:
        core.fire(tn)
    report = core.finish(0.125)
    assert report.saturated_until == 0.125
    assert report.since_saturation == []


def test_an_input_saturated_only_at_first_ends_at_the_input_change() -> None:
    """Saturated at 0, unsaturated after b's copy at 0.25: saturated_until is 0.25, not the horizon."""
    t = topology_from_document({**PAIR, "horizon": 0.5}, "pair")
    core = AgentCore(agent_config(t, 0))
    core.start([0.5, 0.5])
    core.receive(0.0, "b", 1, [-5.0, -5.0])
    core.begin()
    assert core.next_event_time > 0.25
    core.receive(0.25, "b", 2, [0.625, 0.375])
    report = core.finish(0.5)
    assert report.saturated_until == 0.25
    assert [p[0] for p in report.since_saturation] == [0.25]


# --- the sequencer at the horizon and at the budget ----------------------------------------------

LINE = [(1,), (0, 2), (1,)]


def _drain(seq: Sequencer, plans: dict[int, float], replan: dict[int, float]) -> list[tuple[float, int]]:
    """Give every event; a firing agent plans again ``replan[i]`` later (else nothing), its
    neighbours answer with the plans they had."""
    out = []
    while (ev := seq.next_event()) is not None:
        out.append((ev.t, ev.agent))
        plans.pop(ev.agent, None)
        if ev.agent in replan:
            plans[ev.agent] = ev.t + replan[ev.agent]
        for j, tag in list(seq.awaiting.items()):
            assert seq.answer(j, tag, (plans[j], FIRE, -1, 0) if j in plans else None)
    return out


def _started(seq: Sequencer, plans: dict[int, float]) -> dict[int, float]:
    for i in range(len(seq.alive)):
        assert seq.answer(i, START, (plans[i], FIRE, -1, 0) if i in plans else None)
    return plans


def test_a_plan_at_the_horizon_is_given_and_one_after_it_is_not() -> None:
    """t_end is inclusive: a firing planned at t_end happens, one planned just after does not."""
    seq = Sequencer(LINE, 2.0)
    plans = _started(seq, {0: 2.0, 1: math.nextafter(2.0, math.inf), 2: 1.0})
    assert _drain(seq, plans, {}) == [(1.0, 2), (2.0, 0)]


def test_a_crash_at_the_horizon_happens_and_one_after_it_does_not() -> None:
    """A crash at t_end is an event (its report is the agent's final one); after t_end none is."""
    seq = Sequencer(LINE, 2.0, crashes=[(2.0, 1), (math.nextafter(2.0, math.inf), 2)])
    for i in range(3):
        assert seq.answer(i, START, None)
    ev = seq.next_event()
    assert ev is not None and (ev.t, ev.kind, ev.agent) == (2.0, CRASH, 1)
    assert seq.answer(1, Tag(Cause.CRASH, 1, 0), None)
    assert seq.next_event() is None and seq.alive == [True, False, True]


def test_the_event_budget_gives_exactly_max_events() -> None:
    """max_events 3: three events are given, the fourth raises, naming the budget and the time."""
    seq = Sequencer(LINE, 10.0, max_events=3)
    plans = _started(seq, {0: 1.0, 1: 2.0, 2: 3.0})
    with pytest.raises(EventBudgetExceeded) as info:
        _drain(seq, plans, {0: 0.75})
    assert seq.events == 3
    assert str(info.value) == (
        "more than 3 events before t = 10 (the run had reached t = 2.5); raise --max-events if the "
        "network really needs them"
    )


def test_the_budget_counts_crashes_and_names_the_time_of_one() -> None:
    """A crash is an event of the budget too: past it, the text names the crash's time."""
    seq = Sequencer(LINE, 10.0, crashes=[(4.5, 2)], max_events=1)
    plans = _started(seq, {0: 1.0})
    with pytest.raises(EventBudgetExceeded, match=r"the run had reached t = 4\.5\)"):
        _drain(seq, plans, {})
    assert seq.events == 1


def test_a_run_of_exactly_max_events_completes() -> None:
    """A run that needs exactly the budget is not cut off: the budget is on the next event."""
    seq = Sequencer(LINE, 10.0, max_events=3)
    plans = _started(seq, {0: 1.0, 1: 2.0, 2: 3.0})
    assert _drain(seq, plans, {}) == [(1.0, 0), (2.0, 1), (3.0, 2)]
    assert (seq.events, seq.grants) == (3, 3)


# --- the paper's conditions at their bounds ------------------------------------------------------


def test_theta_at_its_bound_is_refused_and_just_above_it_is_taken() -> None:
    """theta > (1 - delta)/beta is strict: theta = 0.25 with delta 0.5, beta 2 is refused."""
    doc = paper_doc()
    doc["protocol"].update(delta=0.5, beta=2.0, theta=0.25)
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "t.yaml")
    assert str(info.value) == "t.yaml: protocol.theta = 0.25 must exceed (1 - delta)/beta = 0.25"
    doc["protocol"]["theta"] = math.nextafter(0.25, 1.0)
    assert topology_from_document(doc, "t.yaml").protocol.theta == math.nextafter(0.25, 1.0)


@pytest.mark.parametrize(
    ("key", "value", "ok"),
    [
        ("rho", 0.0, True), ("rho", math.nextafter(1.0, 0.0), True), ("rho", 1.0, False),
        ("rho", -5e-324, False), ("delta", 0.0, False), ("delta", 1.0, True),
        ("delta", math.nextafter(1.0, 2.0), False), ("saturation", 5e-324, True), ("saturation", 0.0, False),
        ("beta", 0.0, False), ("beta", 5e-324, True), ("psi0", 5e-324, True), ("psi0", 0.0, False),
    ],
)  # fmt: skip
def test_each_condition_at_its_bound(key: str, value: float, ok: bool) -> None:
    """rho in [0, 1), delta in [0, 1], saturation, beta and psi0 > 0, at the bound and one float out.
    (delta = 0 with theta 0.5 and beta 1 breaks the theta bound.)"""
    doc = paper_doc()
    doc["protocol"][key] = value
    if ok:
        assert getattr(topology_from_document(doc, "t.yaml").protocol, key) == value
    else:
        with pytest.raises(TopologyError):
            topology_from_document(doc, "t.yaml")


@pytest.mark.parametrize(
    ("seq", "why"),
    [(2, None), (3, "seq 3 skips ahead of the next, 2 (the sender's own violation)"),
     (10**6, "seq 1000000 skips ahead of the next, 2 (the sender's own violation)"),
     (1, "seq 1 not above the last seen, 1")],
)  # fmt: skip
def test_off_the_wire_only_the_next_seq_is_taken(seq: int, why: str | None) -> None:
    """The wire loses and reorders nothing: after seq 1 only 2 is taken, with the reason said."""
    from etswarm.agents.acceptance import refuse_wire_state

    assert refuse_wire_state(seq, [0.0], dimension=1, last_seq=1) == why
