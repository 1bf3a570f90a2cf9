"""The closed-form law: saturation, psi against an ODE solve, exact first crossings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from etswarm.agents.law import Interval, _settle, first_crossing, sat, trigger_time
from tests.strategies import crossing_intervals, humped_intervals, intervals

pytestmark = pytest.mark.pure


def test_sat_clips_each_component() -> None:
    """sat_D clips component-wise to [-D, D] and leaves small entries alone."""
    assert sat(np.array([-2.0, 0.1, 0.7]), 0.5).tolist() == [-0.5, 0.1, 0.5]


def _exact_psi(iv: Interval, tau: float) -> tuple[float, float]:
    """psi(tau) in exact rational arithmetic (phi_k by 300 series terms), and its scale."""
    from fractions import Fraction as Q

    z = Q(-iv.beta) * Q(tau)
    fact = [math.factorial(k) for k in range(310)]

    def phi(k: int) -> Q:
        return sum((z**m / fact[m + k] for m in range(300)), Q(0))

    ez = sum((z**m / fact[m] for m in range(300)), Q(0))
    a, b, c, g, w, t = (Q(v) for v in (iv.a, iv.b, iv.c, iv.g, iv.gain, tau))
    terms = [
        Q(iv.psi0) * ez,
        Q(iv.delta) * t * (g - w * c) * phi(1),
        -Q(iv.delta) * t * w * t * b * phi(2),
        -Q(iv.delta) * t * w * t * 2 * a * t * phi(3),
    ]
    return float(sum(terms, Q(0))), float(sum(abs(x) for x in terms))


@pytest.mark.parametrize("tau", [0.0, 1e-8, 0.005, 0.0999, 0.1, 0.5, 0.999, 1.0, 3.0, 12.0])
def test_psi_matches_exact_rational_arithmetic(tau: float) -> None:
    """The closed form agrees with exact arithmetic to a few ulps on every series/expm1 branch."""
    iv = Interval(a=0.61, b=-0.013, c=4e-4, g=0.37, psi0=0.5, gain=6624.36, theta=0.5, beta=1.0, delta=1.0)
    ref, scale = _exact_psi(iv, tau)
    assert abs(iv.psi(tau) - ref) <= 8e-16 * scale


@settings(max_examples=60, deadline=None)
@given(intervals(), st.floats(0.001, 3.0))
def test_closed_form_psi_matches_a_high_accuracy_ode_solve(iv: Interval, horizon: float) -> None:
    """psi(tau) in closed form equals the integral of eq. (10) (DOP853, rtol 1e-12)."""

    def rhs(tau: float, y: list[float]) -> list[float]:
        return [-iv.beta * y[0] + iv.delta * (iv.g - iv.gain * iv.error_sq(tau))]

    taus = np.linspace(0.0, horizon, 7)
    sol = solve_ivp(rhs, (0.0, horizon), [iv.psi0], method="DOP853", rtol=1e-12, atol=1e-14, t_eval=taus)
    scale = max(1.0, float(np.max(np.abs(sol.y[0]))))
    for tau, ref in zip(taus, sol.y[0], strict=True):
        assert iv.psi(float(tau)) == pytest.approx(ref, abs=1e-9 * scale)


def _dense(iv: Interval, horizon: float, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    grid = np.linspace(0.0, horizon, n)
    return grid, np.array([iv.trigger(float(t)) for t in grid])


@settings(max_examples=150, deadline=None)
@given(intervals(), st.floats(0.01, 4.0))
def test_first_crossing_agrees_with_dense_sampling(iv: Interval, horizon: float) -> None:
    """The exact crossing is positive, no sample before it is positive, none is missed."""
    tau = first_crossing(iv, horizon)
    grid, values = _dense(iv, horizon)
    tol = 1e-9 * max(1.0, iv.gain * max(iv.a, iv.c, abs(iv.b)))
    positive = np.nonzero(values > tol)[0]
    if tau is None:
        assert positive.size == 0
        return
    assert 0.0 <= tau <= horizon
    assert iv.trigger(tau) > 0.0
    before = grid < tau
    assert np.all(values[before] <= tol)
    if positive.size:
        assert tau <= grid[positive[0]]


@settings(max_examples=60, deadline=None)
@given(intervals())
def test_crossing_at_zero_when_trigger_already_positive(iv: Interval) -> None:
    """F(0) > 0 (a neighbour's broadcast moved the input) fires at once: tau = 0."""
    iv.psi0 = 1e-3
    iv.c = max(iv.c, 1.0)  # large error: theta varpi c well above psi0 + theta g
    iv.b = 0.0
    iv.g = 0.0
    assert iv.trigger(0.0) > 0
    assert first_crossing(iv, 1.0) == 0.0


def test_no_crossing_when_the_agent_is_at_rest() -> None:
    """With s = 0 and e = 0 the trigger function is -psi < 0 forever: no event."""
    iv = Interval(a=0.0, b=0.0, c=0.0, g=0.0, psi0=0.5, gain=1e4, theta=0.5, beta=1.0, delta=1.0)
    assert first_crossing(iv, 100.0) is None


def _tangent_psi0(iv: Interval, horizon: float) -> tuple[float, float]:
    """psi0* and tau* at which F(.; psi0*) touches zero at its interior hump.

    F(tau; psi0) = F(tau; 0) - psi0 exp(-beta tau), so the touch is the local maximum of
    G(tau) = F(tau; 0) exp(beta tau), refined by golden-section search.
    """
    base = Interval(iv.a, iv.b, iv.c, iv.g, 0.0, iv.gain, iv.theta, iv.beta, iv.delta)

    def g(t: float) -> float:
        return base.trigger(t) * math.exp(iv.beta * t)

    grid = np.linspace(0.0, horizon, 20001)
    vals = np.array([g(float(t)) for t in grid])
    k = int(np.argmax(vals[1:-1] >= np.maximum(vals[:-2], vals[2:]))) + 1  # first local max
    lo, hi = grid[k - 1], grid[k + 1]
    ratio = (math.sqrt(5) - 1) / 2
    for _ in range(200):
        m1, m2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if g(m1) < g(m2):
            lo = m1
        else:
            hi = m2
    t_star = 0.5 * (lo + hi)
    return g(t_star), t_star


@settings(max_examples=40, deadline=None)
@given(humped_intervals())
def test_tangency_is_not_a_crossing_but_a_nudge_makes_one(iv: Interval) -> None:
    """F touching zero from below at its hump does not trigger; lifting F slightly does, there."""
    horizon = 20.0
    psi_star, t_star = _tangent_psi0(iv, horizon)
    below = Interval(iv.a, iv.b, iv.c, iv.g, psi_star * (1 + 1e-7), iv.gain, iv.theta, iv.beta, iv.delta)
    assert below.trigger(0.0) < 0.0 and 0.0 < t_star < horizon  # the hump is interior (humped_intervals)
    tau = first_crossing(below, horizon)
    assert tau is None or tau > t_star + 1e-3
    above = Interval(iv.a, iv.b, iv.c, iv.g, psi_star * (1 - 1e-6), iv.gain, iv.theta, iv.beta, iv.delta)
    tau = first_crossing(above, horizon)
    assert tau is not None and abs(tau - t_star) < 0.05 * max(1.0, t_star)


@settings(max_examples=100, deadline=None)
@given(crossing_intervals(), st.floats(0.0, 10.0))
def test_trigger_time_is_exact_to_the_float(iv: Interval, t_ref: float) -> None:
    """The absolute event time t has F > 0 at t and F <= 0 at the float just below it (every draw
    crosses inside the window: crossing_intervals; F(0) > 0 and no crossing have tests of their own)."""
    t = trigger_time(iv, t_ref, t_ref + 3.0)
    assert t is not None and t_ref < t <= t_ref + 3.0
    assert iv.trigger(t - t_ref) > 0.0
    assert iv.trigger(math.nextafter(t, -math.inf) - t_ref) <= 0.0


@settings(max_examples=60, deadline=None)
@given(crossing_intervals(), st.floats(0.0, 5.0), st.sampled_from([-1e-6, -1e-12, 1e-12, 1e-6]))
def test_settling_finds_the_same_float_from_a_rough_estimate(iv: Interval, t_ref: float, off: float) -> None:
    """From an estimate many ulps off, settling still lands on a float where F turns positive (not
    always trigger_time's: rounding can make F change sign more than once within a few ulps)."""
    t = trigger_time(iv, t_ref, t_ref + 3.0)
    assert t is not None and t > t_ref
    rough = t + off * (t - t_ref)
    assert rough > t_ref
    settled = _settle(iv, t_ref, rough, t_ref + 3.0)
    assert abs(settled - t) <= 1e-9 * max(t, 1.0)
    assert iv.trigger(settled - t_ref) > 0.0
    below = math.nextafter(settled, -math.inf)
    assert below <= t_ref or iv.trigger(below - t_ref) <= 0.0
