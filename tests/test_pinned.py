"""Values pinned against an independent computation: the consensus errors and the gauge drift by
hand in numpy, counts against the event log, T_sf against the traces, the trigger function's
derivatives against finite differences, psi's series against exact arithmetic."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etswarm.agents.law import Interval, _phi3_series, _quadratic_step
from etswarm.agents.report import state_at
from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.coordinator.summary import (
    build_summary,
    consensus_error,
    gauge_average,
    gauge_drift,
    percentiles,
)
from etswarm.faults.plan import FaultPlan, LinkRule
from etswarm.topology import Topology, load_topology
from etswarm.topology.initial import initial_states
from tests.strategies import intervals

pytestmark = pytest.mark.pure

PAPER = load_topology("paper-g1")
LEADER = load_topology("paper-g1-leader")
W0 = np.array([0.2, 0.4, 0.6])  # the paper's leader value (docs/design.md, section 6.2)


def _run(t: Topology, t_end: float = 6.0, seed: int = 0, **kw: object) -> SimulationResult:
    return simulate(t, initial_states(t, seed), t_end, trace=True, **kw)  # type: ignore[arg-type]


def _by_hand_error(sigma: list[int], states: list[list[float]], target: list[float] | None) -> float:
    """max_i ||sigma_i x_i - ref|| with plain Python floats (ref: the mean, or the leader value)."""
    gauged = [[s * v for v in x] for s, x in zip(sigma, states, strict=True)]
    d = len(states[0])
    ref = target or [sum(g[k] for g in gauged) / len(gauged) for k in range(d)]
    return max(math.sqrt(sum((g[k] - ref[k]) ** 2 for k in range(d))) for g in gauged)


# --- the consensus errors -----------------------------------------------------------------------


def test_the_leaderless_consensus_error_is_the_gauged_spread_about_the_mean() -> None:
    """paper-g1 at t = 6: the summary's error equals max_i ||sigma_i x_i - mean_j sigma_j x_j||."""
    r = _run(PAPER)
    summary = build_summary(PAPER, "exact", 6.0, r.reports)
    final = [rep.final_state for rep in r.reports]
    expected = _by_hand_error(PAPER.sigma.tolist(), final, None)
    assert summary["consensus_error"] == pytest.approx(expected, rel=1e-12)
    assert 1e-5 < expected < 1e-3  # README: 4e-4


def test_the_leader_follower_error_is_against_plus_or_minus_w0() -> None:
    """paper-g1-leader at t = 6: the error is max_i ||sigma_i x_i - w0||, every agent at +-w0 within
    1.3e-3 (README, rounded: 1.318e-3); against the mean instead of w0 it would be another number."""
    r = _run(LEADER)
    summary = build_summary(LEADER, "exact", 6.0, r.reports)
    final = np.array([rep.final_state for rep in r.reports])
    expected = _by_hand_error(LEADER.sigma.tolist(), final.tolist(), W0.tolist())
    assert summary["consensus_error"] == pytest.approx(expected, rel=1e-12)
    assert 1.3e-3 < expected < 1.33e-3
    for s, x in zip(LEADER.sigma, final, strict=True):
        np.testing.assert_allclose(x, s * W0, atol=1.33e-3)
    about_mean = _by_hand_error(LEADER.sigma.tolist(), final.tolist(), None)
    assert abs(about_mean - expected) > 1e-6


def test_the_consensus_error_over_some_agents_uses_their_own_signs_and_mean() -> None:
    """consensus_error(states of agents 1, 3, 4): their sigmas, their mean; by hand."""
    states = np.array([[1.0, 2.0, 0.5], [0.25, -1.0, 3.0], [-0.75, 0.5, 1.0]])
    got = consensus_error(PAPER, states, [1, 3, 4])
    assert got == pytest.approx(_by_hand_error([1, -1, 1], states.tolist(), None), rel=1e-15)
    got_lf = consensus_error(LEADER, states, [0, 2, 3])
    assert got_lf == pytest.approx(_by_hand_error([1, -1, -1], states.tolist(), W0.tolist()), rel=1e-15)


def test_the_gauge_average_is_the_signed_mean() -> None:
    """gauge_average = (1/n) sum_i sigma_i x_i, by hand, for paper-g1's sigma (+1, +1, -1, -1, +1)."""
    states = np.arange(15, dtype=float).reshape(5, 3) / 7.0
    expected = (states[0] + states[1] - states[2] - states[3] + states[4]) / 5.0
    np.testing.assert_allclose(gauge_average(PAPER, states), expected, rtol=1e-15)


# --- counts and times against the event log and the traces ------------------------------------------


def test_received_counts_every_neighbour_copy_applied() -> None:
    """Without faults each agent applies every broadcast of each neighbour, its x(0) included."""
    r = _run(PAPER, 2.0)
    count = {rep.agent: rep.broadcasts for rep in r.reports}
    for i, rep in enumerate(r.reports):
        expected = sum(count[PAPER.agents[j]] for j, _ in PAPER.neighbours(i))
        assert rep.received == expected and rep.rejected == 0


def test_received_counts_only_what_the_fault_layer_let_through() -> None:
    """With half the copies dropped, received is the sum of the links' delivered into the agent."""
    plan = FaultPlan(seed=5, links=(LinkRule(None, None, drop=0.5),))
    r = _run(PAPER, 2.0, faults=plan)
    for rep in r.reports:
        into = [row for row in r.links if row["to"] == rep.agent]
        assert rep.received == sum(row["delivered"] for row in into)
        assert sum(row["dropped"] for row in into) > 0
        for row in into:
            assert row["delivered"] + row["dropped"] == row["sent"]


def _saturated_until(trace: list[tuple[float, tuple[float, ...], tuple[float, ...]]], level: float,
                     horizon: float) -> float:  # fmt: skip
    """From a trace of (t, x, u_hat) at every input change: where the last saturated input ended."""
    last = max((k for k, (_, _, u) in enumerate(trace) if any(abs(v) > level for v in u)), default=None)
    if last is None:
        return 0.0
    return trace[last + 1][0] if last + 1 < len(trace) else horizon


@pytest.mark.parametrize(("topology", "t_end"), [(PAPER, 6.0), (PAPER, 1.0), (LEADER, 6.0), (LEADER, 0.5)])
def test_saturated_until_and_t_sf_agree_with_the_traces(topology: Topology, t_end: float) -> None:
    """Each agent's saturated_until is the end of its last saturated input in its trace (the horizon
    while still saturated there), and t_sf their maximum."""
    r = _run(topology, t_end)
    level = topology.protocol.saturation
    expected = [_saturated_until(tr, level, t_end) for tr in r.traces]
    assert [rep.saturated_until for rep in r.reports] == expected
    summary = build_summary(topology, "exact", t_end, r.reports)
    assert summary["t_sf"] == max(expected) > 0.0
    if t_end < 1.0:
        assert any(sat == t_end for sat in expected)  # still saturated at the horizon


def test_a_run_that_never_saturates_has_t_sf_zero_and_no_drift() -> None:
    """x0 a hundredth of seed 0's: no input ever exceeds D, t_sf = 0 and the drift is rounding."""
    x0 = initial_states(PAPER, 0) / 100.0
    r = simulate(PAPER, x0, 2.0)
    summary = build_summary(PAPER, "exact", 2.0, r.reports)
    assert summary["t_sf"] == 0.0 and all(rep.saturated_until == 0.0 for rep in r.reports)
    assert summary["gauge_drift"] < 1e-16
    start = gauge_average(PAPER, x0)
    end = gauge_average(PAPER, np.array([rep.final_state for rep in r.reports]))
    np.testing.assert_allclose(end, start, atol=1e-16)


def _state_from_trace(trace: list, level: float, t: float) -> np.ndarray:
    k = max(j for j, (tj, _, _) in enumerate(trace) if tj <= t)
    tk, xk, uk = trace[k]
    return np.asarray(xk) + np.clip(uk, -level, level) * (t - tk)


def test_the_gauge_drift_with_a_crash_is_over_the_survivors_by_hand() -> None:
    """Agent 5 crashes at 3.0 and 30% of copies drop: the drift is ||g(6) - g(T_sf)|| over agents 1-4,
    computed here from the traces; a positive, pinned number (faults break the Remark)."""
    plan = FaultPlan(seed=2, links=(LinkRule(None, None, drop=0.3),), crashes=(("5", 3.0),))
    r = _run(PAPER, 6.0, faults=plan, crashes=plan.crashes)
    summary = build_summary(PAPER, "exact", 6.0, r.reports, links=r.links)
    assert summary["crashed"] == {"5": 3.0}
    level = PAPER.protocol.saturation
    t_sf = summary["t_sf"]
    alive = [0, 1, 2, 3]
    sigma = PAPER.sigma[alive][:, None]
    at_sf = np.array([_state_from_trace(r.traces[i], level, t_sf) for i in alive])
    at_end = np.array([r.reports[i].final_state for i in alive])
    expected = float(np.linalg.norm((sigma * at_end).mean(axis=0) - (sigma * at_sf).mean(axis=0)))
    assert summary["gauge_drift"] == pytest.approx(expected, rel=1e-9, abs=1e-15)
    assert expected > 1e-5
    assert gauge_drift(PAPER, r.reports, t_sf) == summary["gauge_drift"]
    survivors = np.array([r.reports[i].final_state for i in alive])
    assert summary["consensus_error"] == pytest.approx(
        _by_hand_error([1, 1, -1, -1], survivors.tolist(), None), rel=1e-12
    )
    assert r.reports[4].final_state == pytest.approx(_state_from_trace(r.traces[4], level, 3.0).tolist())


def test_state_at_follows_the_trace_from_saturation_on() -> None:
    """state_at(report, t) for t from saturated_until to the horizon is the trace's state at t."""
    r = _run(PAPER, 6.0)
    level = PAPER.protocol.saturation
    for rep, trace in zip(r.reports, r.traces, strict=True):
        assert rep.since_saturation and rep.since_saturation[0][0] == rep.saturated_until
        for t in np.linspace(rep.saturated_until, 6.0, 9):
            np.testing.assert_allclose(state_at(rep, float(t)), _state_from_trace(trace, level, float(t)),
                                       rtol=0, atol=1e-12)  # fmt: skip
        assert state_at(rep, 6.0) == rep.final_state and state_at(rep, 7.0) == rep.final_state
        t0, x0, _ = rep.since_saturation[0]
        assert state_at(rep, t0) == list(x0)
        assert state_at(rep, t0 - 1.0) == list(x0)  # before the record: its first point


def test_the_summary_is_the_reports_and_the_topology() -> None:
    """Every key of build_summary against what it is made of (docs/design.md, Run summary)."""
    plan = FaultPlan(crashes=(("2", 1.5),))
    r = _run(PAPER, 3.0, faults=plan, crashes=plan.crashes, max_silence=0.1)
    s = build_summary(PAPER, "exact", 3.0, r.reports, links=r.links)
    agents = list(PAPER.agents)
    assert s["topology"] == "paper-g1" and s["clock"] == "exact" and s["t_end"] == 3.0
    assert s["agents"] == agents
    assert s["broadcasts"] == {a: sum(b.agent == a for b in r.broadcasts) for a in agents}
    assert s["total_broadcasts"] == len(r.broadcasts)
    assert s["trigger_times"] == {a: [b.t for b in r.broadcasts if b.agent == a] for a in agents}
    assert s["gains"] == dict(zip(agents, PAPER.gains.tolist(), strict=True))
    assert s["bipartition"] == {"1": 1, "2": 1, "3": -1, "4": -1, "5": 1}
    gaps = {a: min(np.diff(s["trigger_times"][a])) for a in agents}
    assert s["min_inter_event"] == gaps
    assert s["final_state"] == {rep.agent: rep.final_state for rep in r.reports}
    assert s["crashed"] == {"2": 1.5}
    assert s["keepalives"] == {rep.agent: rep.keepalives for rep in r.reports}
    assert s["keepalives"] == {"1": 2, "2": 0, "3": 5, "4": 4, "5": 5}
    assert s["links"] == r.links and len(s["links"]) == 2 * len(PAPER.edges)
    assert s["links"][0]["from"] == "1" and s["links"][1] == {**s["links"][1], "from": "2", "to": "1"}
    alive = [0, 2, 3, 4]
    states = [r.reports[i].final_state for i in alive]
    assert s["consensus_error"] == pytest.approx(_by_hand_error([1, -1, -1, 1], states, None), rel=1e-12)


def test_a_summary_from_reports_out_of_order_is_in_agent_order() -> None:
    """The reports may come in any order (the networked clocks): the summary is keyed in file order."""
    r = _run(PAPER, 1.0)
    s = build_summary(PAPER, "exact", 1.0, list(reversed(r.reports)))
    assert list(s["broadcasts"]) == list(PAPER.agents)
    assert s == build_summary(PAPER, "exact", 1.0, r.reports)
    assert s["links"] == [] and s["crashed"] == {}


def test_percentiles_are_by_nearest_rank() -> None:
    """p50 is the lower median, p99 the value at rank floor(0.99 n) (capped), max the largest."""
    assert percentiles([]) == {"p50": None, "p99": None, "max": None}
    assert percentiles([3.0]) == {"p50": 3.0, "p99": 3.0, "max": 3.0}
    assert percentiles([4.0, 1.0, 3.0, 2.0]) == {"p50": 2.0, "p99": 4.0, "max": 4.0}
    values = [float(v) for v in range(200, 0, -1)]
    assert percentiles(values) == {"p50": 100.0, "p99": 199.0, "max": 200.0}
    assert percentiles([float(v) for v in range(1, 101)]) == {"p50": 50.0, "p99": 100.0, "max": 100.0}


# --- the law: derivatives, series, roots ---------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(intervals(), st.floats(0.05, 3.0))
def test_the_derivatives_of_f_are_its_finite_differences(iv: Interval, tau: float) -> None:
    """(F, F', F'') at tau: F is trigger(tau); F' and F'' are central differences of F and F'."""
    f, d1, d2 = iv.trigger_derivatives(tau)
    h = 1e-4 * max(1.0, tau)
    scale = max(1.0, iv.gain * max(iv.a, iv.c, abs(iv.b), 1e-3), iv.psi0)
    assert f == pytest.approx(iv.trigger(tau), rel=1e-12, abs=1e-12 * scale)
    fd1 = (iv.trigger(tau + h) - iv.trigger(tau - h)) / (2 * h)
    fd2 = (iv.trigger_derivatives(tau + h)[1] - iv.trigger_derivatives(tau - h)[1]) / (2 * h)
    assert d1 == pytest.approx(fd1, rel=1e-5, abs=1e-6 * scale)
    assert d2 == pytest.approx(fd2, rel=1e-5, abs=1e-6 * scale)
    assert iv.trigger_slope(tau) == pytest.approx((f, d1), rel=1e-12, abs=1e-12 * scale)
    assert iv.error_sq(tau) == pytest.approx(iv.a * tau * tau + iv.b * tau + iv.c, rel=1e-12, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(intervals())
def test_the_derivatives_at_zero_are_those_of_the_general_formula(iv: Interval) -> None:
    """at_zero (psi = psi0, no exponential) equals trigger_derivatives(0) and the differences at 0+."""
    z = iv.at_zero()
    scale = max(1.0, iv.gain * max(iv.a, iv.c, abs(iv.b), 1e-3), iv.psi0)
    assert z == pytest.approx(iv.trigger_derivatives(0.0), rel=1e-12, abs=1e-12 * scale)
    h = 1e-5
    assert z[1] == pytest.approx((iv.trigger(h) - iv.trigger(0.0)) / h, rel=1e-3, abs=1e-3 * scale)


@settings(max_examples=60, deadline=None)
@given(intervals())
def test_the_inflection_is_the_zero_of_f_second(iv: Interval) -> None:
    """inflection(): F'' changes sign there (concave before, convex after), or never on tau >= 0."""
    tc = iv.inflection()
    f2 = lambda tau: iv.trigger_derivatives(tau)[2]  # noqa: E731
    scale = max(1.0, iv.gain * max(iv.a, iv.c, abs(iv.b), 1e-3), iv.psi0)
    if tc is None:
        assert f2(0.0) >= -1e-9 * scale or iv.a == 0.0
        assert all(f2(t) >= -1e-9 * scale for t in (0.5, 2.0, 8.0)) or iv.a == 0.0
        return
    assert tc > 0.0 and f2(0.0) < 0.0
    if tc == math.inf:  # q2 so small that -F''(0) / 2 q2 overflows: concave on every window
        assert iv.inflection(f2(0.0)) == tc
        return
    assert abs(f2(tc)) <= 1e-9 * abs(f2(0.0))
    assert f2(tc * 0.9) <= 1e-12 * scale and f2(tc * 1.1 + 1e-9) >= -1e-12 * scale
    assert iv.inflection(f2(0.0)) == tc


def test_the_inflection_of_a_humped_interval() -> None:
    """e0 = 3 s: F''(0) < 0 and F'' = 0 at tau_c = ln(1 - F''(0) / 2 q2) / beta, with
    q2 = varpi a (theta + delta / beta)."""
    iv = Interval(a=0.29, b=-1.74, c=2.61, g=0.0, psi0=1.0, gain=0.5 / 0.29, theta=0.5, beta=2.0, delta=0.5)
    f2_0 = iv.trigger_derivatives(0.0)[2]
    q2 = iv.gain * iv.a * (iv.theta + iv.delta / iv.beta)
    assert f2_0 < 0.0 < q2
    tc = iv.inflection()
    assert tc == pytest.approx(math.log(1.0 - f2_0 / (2.0 * q2)) / 2.0, rel=1e-14)
    assert abs(iv.trigger_derivatives(tc)[2]) < 1e-13
    assert iv.trigger_derivatives(0.9 * tc)[2] < 0.0 < iv.trigger_derivatives(1.1 * tc)[2]


def _exact_phi3(z: float) -> float:
    q = Fraction(z)
    return float(sum((q**m / math.factorial(m + 3) for m in range(60)), Fraction(0)))


@pytest.mark.parametrize("z", [0.0, 0.004, -0.004, 0.05, -0.05, -0.0999, 0.3, -0.3, 0.9, -0.9, -0.999])
def test_phi3_by_series_is_exact_on_every_branch(z: float) -> None:
    """phi_3(z) = sum_m z^m / (m + 3)! to an ulp on the 7-, 12- and 19-term branches, either sign."""
    assert _phi3_series(z) == pytest.approx(_exact_phi3(z), rel=4e-16)


@pytest.mark.parametrize(
    ("f", "d", "dd", "root"),
    [
        (-1.0, 2.0, 0.0, 0.5),  # linear
        (-1.0, -2.0, 0.0, None),  # linear, going away
        (-1.0, 0.0, 0.0, None),
        (-2.0, 0.0, 1.0, 2.0),  # h^2 / 2 = 2
        (-1.0, 1.0, 2.0, (math.sqrt(5.0) - 1.0) / 2.0),  # h^2 + h - 1 = 0
        (-1.0, 3.0, -2.0, (3.0 - math.sqrt(5.0)) / 2.0),  # -h^2 + 3h - 1: the smaller positive root
        (-1.0, 1.0, -2.0, None),  # -h^2 + h - 1 has no real root
        (-1.0, -3.0, 2.0, (3.0 + math.sqrt(13.0)) / 2.0),  # h^2 - 3h - 1: its one positive root
        (0.0, 1.0, 2.0, None),  # f = 0: no positive root but h = -1/2
    ],
)
def test_the_quadratic_step_is_the_smallest_positive_root(
    f: float, d: float, dd: float, root: float | None
) -> None:
    """_quadratic_step solves f + d h + dd h^2 / 2 = 0 for its smallest positive h."""
    got = _quadratic_step(f, d, dd)
    if root is None:
        assert got is None
    else:
        assert got == pytest.approx(root, rel=1e-15)


@pytest.mark.source_only
@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-20"])
def test_a_plan_costs_a_few_evaluations_of_psi(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """architecture.md: "most plans cost about five evaluations of psi" (Halley from the Taylor
    parabola, then the settling step). Over two seconds: at most 4.5 on average, never above 8."""
    import etswarm.agents.laws.dynamic

    calls = [0]
    per_plan: list[int] = []
    psi, plan = Interval.psi, etswarm.agents.laws.dynamic.trigger_time

    def counting_psi(self: Interval, tau: float) -> float:
        calls[0] += 1
        return psi(self, tau)

    def counting_plan(iv: Interval, t_ref: float, t_end: float) -> float | None:
        before = calls[0]
        out = plan(iv, t_ref, t_end)
        per_plan.append(calls[0] - before)
        return out

    monkeypatch.setattr(Interval, "psi", counting_psi)
    monkeypatch.setattr(etswarm.agents.laws.dynamic, "trigger_time", counting_plan)
    t = load_topology(name)
    simulate(t, initial_states(t, 0), 2.0)
    assert len(per_plan) > 500
    assert sum(per_plan) / len(per_plan) <= 4.5 and max(per_plan) <= 8
