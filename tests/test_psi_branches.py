"""psi on the expm1 branch just past the series' reach: exact to a few ulps at |z| in (1, 2)."""

from __future__ import annotations

import pytest

from etswarm.agents.law import Interval
from tests.test_law import _exact_psi

pytestmark = pytest.mark.pure


@pytest.mark.parametrize("tau", [1.25, 1.5, 1.9, 1.99])
def test_psi_past_the_series_branch_matches_exact_arithmetic(tau: float) -> None:
    """|z| = beta tau >= 1 uses expm1 and the recurrences; the 19-term series would be off by
    tens of ulps by |z| = 2, so this pins which branch is taken there."""
    iv = Interval(a=0.61, b=-0.013, c=4e-4, g=0.37, psi0=0.5, gain=6624.36, theta=0.5, beta=1.0, delta=1.0)
    ref, scale = _exact_psi(iv, tau)
    assert abs(iv.psi(tau) - ref) <= 8e-16 * scale
