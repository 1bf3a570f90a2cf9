"""Intervals that the root finder's piecewise search must get exactly right, found by sampling
(each pinned with the dense-sampling or float-by-float evidence that makes it the right answer)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etswarm.agents.law import Interval, first_crossing, trigger_time

pytestmark = pytest.mark.pure

# F concave from 0 to its inflection at 0.927 and rising there: the crossing at 0.0557 lies on the
# concave piece, which only exists because the search splits at the inflection.
SPLIT = Interval(0.6263185549260417, -3.2659057691493683, 4.260287591836423, 0.1725240915562666,
                 2.119770766163952, 0.4095310223536026, 1.0552537020074577, 4.894134047278282,
                 0.4396894348356166)  # fmt: skip
# F changes sign three times within three ulps of 0.9716 (rounding): the event is the first of them.
NOISY = Interval(0.5324847332770822, -0.7884205216635586, 0.2959172643217937, 0.2104067905131109,
                 3.1846333449540256, 18.270797677721806, 0.4074479721219476, 2.7821515287811427,
                 0.37821254053491393)  # fmt: skip


def _first_positive_sample(iv: Interval, horizon: float, n: int = 200_001) -> float:
    grid = np.linspace(0.0, horizon, n)
    values = np.array([iv.trigger(float(t)) for t in grid])
    return float(grid[int(np.argmax(values > 0.0))])


def test_a_crossing_on_the_concave_piece_before_the_inflection() -> None:
    """F''(0) < 0 < F'(0), inflection at 0.927, crossing at 0.0557 (dense sampling agrees)."""
    f, d1, d2 = SPLIT.at_zero()
    assert f < 0.0 < d1 and d2 < 0.0
    tc = SPLIT.inflection()
    assert tc is not None and 0.9 < tc < 0.95
    tau = first_crossing(SPLIT, 3.0)
    assert tau is not None and abs(tau - _first_positive_sample(SPLIT, 3.0)) < 2e-5
    assert tau == 0.055674094902483
    assert SPLIT.trigger(tau) > 0.0 >= SPLIT.trigger(math.nextafter(tau, 0.0))
    assert trigger_time(SPLIT, 1.5, 4.5) == 1.5556740949024832
    assert first_crossing(SPLIT, 0.05) is None


def test_among_float_boundaries_within_rounding_the_first_is_the_event() -> None:
    """Around 0.9716 F is positive at ...6292, not at the float before it, negative again at ...6292 + 1
    ulp: the first crossing is ...6292, not a later boundary."""
    tau = first_crossing(NOISY, 10.0)
    assert tau == 0.97159381416292
    below, above = math.nextafter(tau, 0.0), math.nextafter(tau, 1.0)
    assert NOISY.trigger(below) <= 0.0 < NOISY.trigger(tau) and NOISY.trigger(above) <= 0.0
    assert abs(tau - _first_positive_sample(NOISY, 10.0)) < 1e-4
    assert trigger_time(NOISY, 1.5, 11.5) == 2.4715938141629206


# F exactly 0 at the interval's start (theta (varpi c - g) = psi0 in floats): not positive, so no
# event at tau = 0. DIP falls first (F'(0) < 0) and crosses at 1.80 on its convex piece; RISE
# rises at once (F'(0) > 0) and crosses where rounding first lets F(tau) above F(0) = 0. Found
# by sampling: a start taken as a crossing (F(0) >= 0) settles upward from tau = 0 and lands on
# another float boundary of the rounding noise (1.8022701009611943 and 6.252093388218873e-17).
DIP = Interval(1.2990922710509967, -1.96318024578246, 0.0, 0.0, 0.0, 1.0, 0.5, 1.0, 1.7743443319520953)
RISE = Interval(1.3908456758528507, -0.9317709955177769, 1.0, 0.5, 1.75, 4.0, 0.5, 1.0,
                0.5073605891141332)  # fmt: skip


@pytest.mark.parametrize(
    ("iv", "slope_sign", "expected"),
    [(DIP, -1.0, 1.8022701009611937), (RISE, 1.0, 5.551115123125784e-17)],
    ids=["dip", "rise"],
)
def test_f_exactly_zero_at_the_start_is_no_crossing(iv: Interval, slope_sign: float, expected: float) -> None:
    """F(0) == 0.0 exactly: the event is the first float boundary after 0 where F turns positive,
    pinned, with no positive float among the 200 below it."""
    f0, d0, _ = iv.at_zero()
    assert f0 == 0.0 and math.copysign(1.0, d0) == slope_sign
    tau = first_crossing(iv, 10.0)
    assert tau == expected
    assert iv.trigger(tau) > 0.0 >= iv.trigger(math.nextafter(tau, 0.0))
    below = tau
    for _ in range(200):
        below = math.nextafter(below, 0.0)
        assert iv.trigger(below) <= 0.0
    assert trigger_time(iv, 0.0, 10.0) == expected
    assert first_crossing(iv, tau / 2) is None  # nothing before it, not even at tau = 0
