"""A rounding tangency whose settling walk lands on t_end itself, F not positive there: no event."""

from __future__ import annotations

import math

import pytest

from etswarm.agents.law import _crossing, trigger_time
from tests.test_boundaries import _tangent

pytestmark = pytest.mark.pure


def test_a_horizon_on_the_floats_settling_walks_through_is_no_event() -> None:
    """psi0 = psi0* (1 - 1.6e-15): the search estimates a crossing at 2.3333328, F is not positive
    from there to past 2.33334; with t_end on any float the walk up visits (tau + ulp (2^k - 1),
    k up to 40) the answer is None, not t_end."""
    iv, t_star = _tangent(-1.6e-15)
    tau = _crossing(iv, t_star + 1e-4)
    assert tau is not None
    hi, step = math.nextafter(tau, math.inf), math.ulp(tau)
    for _ in range(40):
        if hi > t_star + 1e-4:
            break
        assert trigger_time(iv, 0.0, hi) is None, hi
        hi, step = hi + step, 2.0 * step
