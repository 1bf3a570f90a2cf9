"""Each law's next firing on one interval, against an independent search: the first float where
the law's F > 0 (the float below it is not), or the first grid instant k h (computed as k * h)
where the law fires; and the rules of their formulas (docs/design.md, Trigger laws)."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etswarm.agents.laws.periodic import PeriodicLaw
from etswarm.agents.laws.petc import PetcLaw
from etswarm.agents.laws.static import StaticCondition, StaticLaw
from etswarm.agents.laws.threshold import ThresholdCondition, ThresholdLaw
from tests.strategies import condition_coefficients, threshold_laws

pytestmark = pytest.mark.pure

WINDOW = 6.0
SAMPLES = 3000
Coefficients = tuple[float, float, float, float]


def _first_positive_float(f: object, t_ref: float, t_end: float) -> float | None:
    """The first float t in [t_ref, t_end] with F(t - t_ref) > 0, searched without the law's root
    finder: F sampled on a dense grid, then a bisection over the floats of the first bracket."""
    trigger = f.trigger  # type: ignore[attr-defined]
    if trigger(0.0) > 0.0:
        return t_ref
    lo = t_ref
    for k in range(1, SAMPLES + 1):
        hi = t_ref + (t_end - t_ref) * k / SAMPLES
        if trigger(hi - t_ref) > 0.0:
            while math.nextafter(lo, math.inf) < hi:
                mid = lo + 0.5 * (hi - lo)
                if mid <= lo or mid >= hi:
                    mid = math.nextafter(lo, math.inf)
                if trigger(mid - t_ref) > 0.0:
                    hi = mid
                else:
                    lo = mid
            return hi
        lo = hi
    return None


def _agrees(f: object, got: float, t_ref: float, t_end: float) -> None:
    """``got`` is the law's next firing: F > 0 there and not at the float below (unless t_ref),
    and it is the independent search's float (or, if that search stepped over a narrow hump, an
    earlier crossing it missed)."""
    trigger = f.trigger  # type: ignore[attr-defined]
    want = _first_positive_float(f, t_ref, t_end)
    if got == math.inf:
        assert want is None
        return
    assert t_ref <= got <= t_end
    assert trigger(got - t_ref) > 0.0
    below = math.nextafter(got, -math.inf)
    assert got == t_ref or trigger(below - t_ref) <= 0.0
    assert want is not None and got <= want
    if want - got > (t_end - t_ref) / SAMPLES:  # a hump between two samples: the law saw it
        return
    assert abs(want - got) <= 64 * math.ulp(want)  # the same float, or F's rounding noise there


@settings(max_examples=300, deadline=None)
@given(condition_coefficients(), st.floats(1.0, 2e4), st.floats(0.0, 10.0))
def test_the_static_law_fires_at_the_first_float_where_its_condition_holds(
    coefficients: Coefficients, gain: float, t_ref: float
) -> None:
    """static: F = varpi ||e||^2 - g; its next firing is the independent search's float."""
    law = StaticLaw(gain)
    law.start_interval(t_ref, *coefficients)
    _agrees(law.condition, law.next_trigger(t_ref + WINDOW), t_ref, t_ref + WINDOW)


@settings(max_examples=300, deadline=None)
@given(condition_coefficients(), threshold_laws(), st.floats(0.0, 5.0))
def test_the_threshold_law_fires_at_the_first_float_where_the_error_passes_it(
    coefficients: Coefficients, params: tuple[float, float, float], t_ref: float
) -> None:
    """threshold: F = ||e||^2 - (c0 + c1 e^(-alpha t))^2 (concave, then convex); the next firing is
    the independent search's float, humps included."""
    law = ThresholdLaw(*params)
    a, b, c, g = coefficients
    law.start_interval(t_ref, a, b, c, g)
    _agrees(law.condition, law.next_trigger(t_ref + WINDOW), t_ref, t_ref + WINDOW)


@settings(max_examples=200, deadline=None)
@given(condition_coefficients(), threshold_laws(), st.floats(0.0, 5.0), st.floats(0.0, 6.0))
def test_the_threshold_conditions_formula_and_derivatives(
    coefficients: Coefficients, params: tuple[float, float, float], t_ref: float, tau: float
) -> None:
    """F, F' and F'' of the threshold condition against the formula in exact arithmetic (the
    exponential as a float: it is the one inexact step) and the zero of F'' where F'' changes sign."""
    a, b, c, _ = coefficients
    c0, c1, alpha = params
    q = c1 * math.exp(-alpha * t_ref)
    cond = ThresholdCondition(a, b, c, c0, q, alpha)
    y = Fraction(q) * Fraction(math.exp(-alpha * tau))
    A, B, C, T, Al = (Fraction(v) for v in (a, b, c, tau, alpha))
    f = A * T * T + B * T + C - (Fraction(c0) + y) ** 2
    df = 2 * A * T + B + 2 * Al * y * (Fraction(c0) + y)
    ddf = 2 * A - 2 * Al * Al * y * (Fraction(c0) + 2 * y)
    scale = 1.0 + a * tau * tau + abs(b) * tau + c + (c0 + q) ** 2
    got = cond.trigger_derivatives(tau)
    for value, exact, size in ((got[0], f, scale), (got[1], df, scale * (1 + alpha)),
                               (got[2], ddf, scale * (1 + alpha) ** 2)):  # fmt: skip
        assert abs(Fraction(value) - exact) <= Fraction(1e-13) * Fraction(size)
    assert cond.trigger(tau) == got[0] and cond.trigger_slope(tau) == got[:2]
    assert cond.at_zero() == cond.trigger_derivatives(0.0)
    tc = cond.inflection()
    if tc is not None:
        assert tc > 0.0
        assert cond.trigger_derivatives(0.5 * tc)[2] < 0.0 < cond.trigger_derivatives(2.0 * tc + 1e-9)[2]


@settings(max_examples=200, deadline=None)
@given(condition_coefficients(), st.floats(1.0, 2e4), st.floats(0.0, 10.0))
def test_the_static_conditions_formula(coefficients: Coefficients, gain: float, t_ref: float) -> None:
    """F = varpi (a tau^2 + b tau + c) - g with F' and F'' = 2 varpi a, and no inflection."""
    a, b, c, g = coefficients
    cond = StaticCondition(a, b, c, g, gain)
    for tau in (0.0, 0.5, 2.0):
        f, df, ddf = cond.trigger_derivatives(tau)
        assert f == gain * ((a * tau + b) * tau + c) - g == cond.trigger(tau)
        assert (df, ddf) == (gain * (2.0 * a * tau + b), 2.0 * gain * a)
    assert cond.at_zero() == cond.trigger_derivatives(0.0) and cond.inflection() is None


def test_after_its_own_broadcast_no_law_fires_at_once() -> None:
    """e = 0 after a broadcast: static F(0) = -g <= 0, threshold F(0) = -(c0 + q)^2 <= 0, and at
    g = 0 or an underflowed threshold F(0) = 0 is not a firing (F > 0 is strict)."""
    for g in (0.0, 0.3):
        law = StaticLaw(100.0)
        law.start_interval(1.0, 0.0, 0.0, 0.0, g)
        assert law.next_trigger(5.0) == math.inf  # s = 0: no motion, no error
        law.start_interval(1.0, 0.25, 0.0, 0.0, g)
        assert law.next_trigger(5.0) > 1.0
    late = ThresholdLaw(0.0, 0.5, 5.0)
    late.start_interval(200.0, 0.25, 0.0, 0.0, 0.0)  # 0.5 e^-1000 underflows to 0
    assert late.condition.q == 0.0 and late.condition.at_zero()[0] == 0.0
    assert late.next_trigger(201.0) == math.nextafter(200.0, math.inf)  # the collapse: one ulp


# -- the grid laws -------------------------------------------------------------------------------
def _started(law: PeriodicLaw, coefficients: Coefficients) -> None:
    law.start_interval(0.0, 0.0, 0.0, 0.0, 0.0)  # the core's interval before the start
    law.fired(0.0)  # the broadcast at t = 0
    law.start_interval(0.0, *coefficients)


@settings(max_examples=200, deadline=None)
@given(condition_coefficients(), st.sampled_from([0.01, 0.05, 0.1, 0.3, 1 / 3]), st.floats(0.0, 3.0))
def test_periodic_fires_at_every_grid_instant_computed_as_k_h(
    coefficients: Coefficients, h: float, t_change: float
) -> None:
    """periodic: after the start its firings are k h for k = 1, 2, ... exactly (k * h, never a sum),
    whatever its error and whenever its input changes; the lower bound is the next instant."""
    law = PeriodicLaw(h)
    _started(law, coefficients)
    fired: list[float] = []
    t = 0.0
    while (nxt := law.next_trigger(4.0)) != math.inf:
        assert law.earliest_fire(t) == nxt
        if t < t_change < nxt:  # a neighbour's copy between two instants changes nothing
            law.start_interval(t_change, *coefficients)
            assert law.next_trigger(4.0) == nxt
        fired.append(nxt)
        law.fired(nxt)
        law.start_interval(nxt, coefficients[0], 0.0, 0.0, coefficients[3])
        t = nxt
    assert fired == [k * h for k in range(1, math.floor(4.0 / h + 1e-9) + 1) if k * h <= 4.0]


def _grid_scan(cond: StaticCondition, t_ref: float, h: float, k0: int, t_end: float) -> float:
    """The first k h (k >= k0) at or before t_end where F(k h - t_ref) > 0, by trying each one."""
    k = k0
    while k * h <= t_end:
        if cond.trigger(k * h - t_ref) > 0.0:
            return k * h
        k += 1
    return math.inf


@settings(max_examples=300, deadline=None)
@given(condition_coefficients(), st.floats(1.0, 2e4), st.sampled_from([0.001, 0.01, 0.05, 0.1 / 3]),
       st.floats(0.0, 3.0))  # fmt: skip
def test_petc_fires_at_the_first_grid_instant_where_the_static_condition_holds(
    coefficients: Coefficients, gain: float, h: float, t_ref: float
) -> None:
    """petc: the next firing is the first k h after t_ref at which varpi ||e||^2 > g, the same
    instant as trying every grid instant in turn, and exactly k * h."""
    law = PetcLaw(h, gain)
    law.start_interval(0.0, 0.0, 0.0, 0.0, 0.0)
    law.fired(0.0)
    law.fired(t_ref)  # every instant up to t_ref decided (as after a broadcast at t_ref)
    law.start_interval(t_ref, *coefficients)
    k0 = law.next_k
    assert k0 * h > t_ref >= (k0 - 1) * h
    got = law.next_trigger(t_ref + WINDOW)
    assert got == _grid_scan(law.condition, t_ref, h, k0, t_ref + WINDOW)
    if got != math.inf:
        assert got == round(got / h) * h
        assert law.earliest_fire(t_ref) == k0 * h <= got


def test_an_instant_is_decided_on_what_the_agent_held_before_it() -> None:
    """petc rule 2: a copy applied at k h itself does not enter the decision at k h, whichever way
    it turns the condition; the instant after is decided on the new interval."""
    h = 0.1
    for before, after in (((0.01, -0.2, 0.01, 0.0), (0.01, -0.2, 0.01, 1e6)),
                          ((0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 1.0, 0.0))):  # fmt: skip
        law = PetcLaw(h, 1.0)
        _started(law, before)
        holds_before = law.condition.trigger(h) > 0.0
        law.start_interval(h, *after)  # a neighbour's broadcast of the instant h, applied at h
        assert (law.next_trigger(10.0) == h) is holds_before
        law.start_interval(h, *after)  # and a second one at the same instant: still decided
        assert (law.next_trigger(10.0) == h) is holds_before


def test_a_late_clock_fires_a_grid_instant_it_slept_through() -> None:
    """Real time (rule 4): an instant that held while the agent slept fires at once when it next
    looks; after that firing, the next instant after it."""
    law = PeriodicLaw(0.1)
    _started(law, (0.01, 0.0, 0.0, 0.0))
    law.start_interval(0.2537, 0.01, 0.0, 0.0, 0.0)  # a copy at 0.2537: the agent slept through 0.1
    assert law.next_trigger(10.0) == 0.1 and law.earliest_fire(0.2537) == 0.2537
    law.fired(0.2537)
    law.start_interval(0.2537, 0.01, 0.0, 0.0, 0.0)
    assert law.next_trigger(10.0) == 3 * 0.1


def test_the_grid_index_is_exact_at_float_boundaries() -> None:
    """first_after(t) is the first k with k h > t, also where t / h rounds across an integer."""
    law = PeriodicLaw(0.1)
    for k in range(200):
        t = k * 0.1
        assert law.first_after(t) == k + 1
        assert law.first_after(math.nextafter(t, -math.inf)) == k
