"""A weight with two negative eigenvalues and one positive is indefinite, not negative definite."""

from __future__ import annotations

import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import _check_weight

pytestmark = pytest.mark.pure


def test_two_negative_eigenvalues_and_a_positive_one_are_indefinite() -> None:
    """diag(-2, -1, 3): the largest eigenvalue decides that it is not negative (semi-)definite."""
    with pytest.raises(TopologyError, match=r"^w: weight is indefinite \(eigenvalues -2, -1, 3\)$"):
        _check_weight("w", [[-2.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 3.0]], 3)
    negative = [[-2.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -3.0]]
    _, sign, eig, lam, definite = _check_weight("w", negative, 3)
    assert (sign, definite, lam, eig.tolist()) == (-1, True, 3.0, [-3.0, -2.0, -1.0])
