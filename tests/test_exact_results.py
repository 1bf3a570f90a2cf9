"""Results exact to the float and the cost of getting them: the papers' runs pinned to the bit,
the root finder's corners (a hump that crosses and falls back, a tangency at the horizon, a slow
crossing), what settling costs from k ulps off, the quadratic step's every branch, and a run in
which every agent crashes."""

from __future__ import annotations

import hashlib
import math

import pytest

from etswarm.agents.law import Interval, _crossing, _quadratic_step, _settle, first_crossing, trigger_time
from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.coordinator.summary import build_summary, gauge_drift
from etswarm.faults.plan import FaultPlan
from etswarm.topology import Topology, load_topology
from etswarm.topology.initial import initial_states
from tests.test_boundaries import _tangent

pytestmark = pytest.mark.pure

PAPER = load_topology("paper-g1")
LEADER = load_topology("paper-g1-leader")


def _run(t: Topology, t_end: float = 6.0, **kw: object) -> SimulationResult:
    return simulate(t, initial_states(t, 0), t_end, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("f", "d", "dd", "root"),
    [
        (-1.0, 0.5, 0.0, 2.0),  # linear with a slope below 1
        (-1.0, 2.0, -2.0, 1.0),  # -h^2 + 2h - 1 = -(h - 1)^2: the double root (disc = 0)
        (-0.1, 0.5, -1.0, (1.0 - math.sqrt(0.2)) / 2.0),  # disc = 0.05, between 0 and 1
        (-1.0, 1e8, 1.0, 1e-8),  # h^2 / 2 + 1e8 h - 1: the small root, free of cancellation
        (0.0, 0.0, 1.0, None),  # h^2 / 2 = 0: only h = 0, which is not positive
        (-0.5, -0.25, 0.5, 2.0),  # h^2 / 4 - h / 4 - 1 / 2 = 0: h = 2 or -1
    ],
)
def test_the_quadratic_step_on_every_branch(f: float, d: float, dd: float, root: float | None) -> None:
    """_quadratic_step: the smallest positive root of f + d h + dd h^2 / 2 on each of its branches."""
    got = _quadratic_step(f, d, dd)
    if root is None:
        assert got is None
    else:
        assert got == pytest.approx(root, rel=1e-15)


def test_a_hump_that_crosses_zero_is_the_event_though_f_falls_back_after_it() -> None:
    """F'(0) > 0 > F''(0): F rises over zero at 0.168, falls below it again at 1.469 and crosses
    for good at 1.753; the event is the first crossing, on the concave piece (the top of the hump is
    the zero of F' there, found by bisection)."""
    iv = Interval(a=0.288, b=-0.943, c=0.772, g=0.0, psi0=4.258, gain=3.35, theta=1.272, beta=2.444,
                  delta=0.549)  # fmt: skip
    f, d1, d2 = iv.at_zero()
    assert f < 0.0 < d1 and d2 < 0.0
    assert iv.trigger(1.6) < 0.0 < iv.trigger(1.0) and iv.trigger(1.8) > 0.0
    for horizon in (1.0, 5.0):
        tau = first_crossing(iv, horizon)
        assert tau is not None and abs(tau - 0.168) < 1e-3
        assert iv.trigger(tau) > 0.0 >= iv.trigger(math.nextafter(tau, 0.0))
    assert first_crossing(iv, 0.1) is None


def test_settling_that_reaches_the_horizon_itself_without_f_positive_is_no_event() -> None:
    """The same rounding tangency, with t_end on one of the floats settling walks up through: at
    t_end F is still not positive, so that is no event at t_end (nor anywhere)."""
    iv, t_star = _tangent(-1.6e-15)
    tau = _crossing(iv, t_star + 1e-4)
    assert tau is not None
    hi, step = math.nextafter(tau, math.inf), math.ulp(tau)
    for _ in range(24):  # the floats settling visits: tau + ulp (2^k - 1)
        assert iv.trigger(hi) <= 0.0
        assert trigger_time(iv, 0.0, hi) is None
        hi, step = hi + step, 2.0 * step


def _all_crashed() -> SimulationResult:
    """paper-g1 with every agent crashed before t = 2 (etswarm.faults.parse refuses such a plan on the command
    line; the exact clock and the summary functions take it)."""
    plan = FaultPlan(crashes=tuple((a, 0.5 + 0.125 * k) for k, a in enumerate(PAPER.agents)))
    return _run(PAPER, 2.0, faults=plan, crashes=plan.crashes)


def test_with_every_agent_crashed_the_drift_is_zero() -> None:
    """gauge_drift over no survivors is 0.0 (nothing is alive at the horizon to drift)."""
    r = _all_crashed()
    assert [rep.crashed for rep in r.reports] == [0.5, 0.625, 0.75, 0.875, 1.0]
    assert gauge_drift(PAPER, r.reports, 1.0) == 0.0


def test_with_every_agent_crashed_the_summary_has_no_consensus_error() -> None:
    """No survivor: consensus_error 0.0 and gauge_drift 0.0, as the summary's code intends."""
    r = _all_crashed()
    s = build_summary(PAPER, "exact", 2.0, r.reports, links=r.links)
    assert (s["consensus_error"], s["gauge_drift"]) == (0.0, 0.0)


class _CountingInterval(Interval):
    """An interval that counts its evaluations of F."""

    __slots__ = ("calls",)

    def trigger(self, tau: float) -> float:
        self.calls += 1
        return super().trigger(tau)


@pytest.mark.source_only
@pytest.mark.parametrize("ulps", [1, 3, 10, 100, 10_000])
@pytest.mark.parametrize("side", [-1, 1])
def test_settling_from_k_ulps_off_costs_about_2_log2_k_evaluations(ulps: int, side: int) -> None:
    """_settle widens the bracket by doubling from the estimate, then bisects over the floats: from k
    ulps above or below the boundary it evaluates F at most 2 log2(k) + 4 times, and finds it."""
    base = Interval(a=0.61, b=0.0, c=0.0, g=0.37, psi0=0.5, gain=6624.36, theta=0.5, beta=1.0, delta=1.0)
    iv = _CountingInterval(base.a, base.b, base.c, base.g, base.psi0, base.gain, 0.5, 1.0, 1.0)
    t_ref, t_end = 1.0, 4.0
    t = trigger_time(base, t_ref, t_end)
    assert t is not None
    rough = t + side * ulps * math.ulp(t)
    iv.calls = 0
    settled = _settle(iv, t_ref, rough, t_end)
    assert iv.trigger(settled - t_ref) > 0.0 >= iv.trigger(math.nextafter(settled, 0.0) - t_ref)
    assert abs(settled - t) <= 2 * math.ulp(t)
    assert iv.calls - 2 <= 2 * math.log2(ulps) + 4


@pytest.mark.parametrize(
    ("topology", "counts", "t_sf", "error", "digest"),
    [
        (PAPER, {"1": 94, "2": 103, "3": 102, "4": 84, "5": 96}, 1.8544868, 3.9458662e-4, "0ac4dac38f386a2b"),
        (
            LEADER,
            {"1": 112, "2": 124, "3": 152, "4": 101, "5": 125},
            2.8630664,
            1.3180252e-3,
            "63661551549e99ce",
        ),
    ],
    ids=["paper-g1", "paper-g1-leader"],
)
def test_the_papers_runs_are_pinned_to_the_bit(
    topology: Topology, counts: dict[str, int], t_sf: float, error: float, digest: str
) -> None:
    """x0 seed 0 to t = 6: the README's figures (479 and 614 broadcasts, T_sf, the consensus error)
    and a digest of every broadcast (agent, seq, t, x_hat) to the bit. The law is exact to the float,
    so any change in its arithmetic (even an order of additions) shows here; a deliberate one updates
    the digest."""
    r = simulate(topology, initial_states(topology, 0))
    s = build_summary(topology, "exact", 6.0, r.reports)
    assert s["broadcasts"] == counts
    assert s["t_sf"] == pytest.approx(t_sf, rel=1e-7)
    assert s["consensus_error"] == pytest.approx(error, rel=1e-7)
    log = repr([(b.agent, b.seq, b.t, b.x_hat) for b in r.broadcasts])
    assert hashlib.sha256(log.encode()).hexdigest()[:16] == digest


class _CountingPsi(Interval):
    """An interval that counts its evaluations of psi."""

    __slots__ = ("calls",)

    def psi(self, tau: float) -> float:
        self.calls += 1
        return super().psi(tau)


@pytest.mark.source_only
@pytest.mark.parametrize(
    ("a", "psi0", "gain", "g"), [(0.01, 0.01, 1.0, 0.0), (0.04, 0.02, 2.0, 0.0), (0.0025, 0.05, 3.0, 0.001),
                                 (0.2, 0.5, 0.5, 0.05)],
)  # fmt: skip
def test_a_slow_crossing_costs_a_few_evaluations_too(a: float, psi0: float, gain: float, g: float) -> None:
    """Small gains make F' well below 1 at the crossing: Halley's steps still converge in a few
    evaluations of psi (no fall-back to bisection), and the crossing is exact to the float."""
    iv = _CountingPsi(a, 0.0, 0.0, g, psi0, gain, 1.0, 1.0, 1.0)
    iv.calls = 0
    tau = first_crossing(iv, 50.0)
    assert tau is not None and 0.0 < iv.trigger_derivatives(tau)[1] < 1.0
    assert iv.calls <= 10
    assert iv.trigger(tau) > 0.0 >= iv.trigger(math.nextafter(tau, 0.0))
