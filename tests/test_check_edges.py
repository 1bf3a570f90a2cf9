"""topology/checks.py at its exact edges: an eigenvalue equal to the tolerance, a two-agent network
with no edge at all."""

from __future__ import annotations

from typing import Any

import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import _check_weight
from etswarm.topology.load import topology_from_document

pytestmark = pytest.mark.pure


@pytest.mark.parametrize(
    ("weight", "sign", "definite"),
    [
        ([[2.0, 0.0], [0.0, 2e-9]], 1, False),  # an eigenvalue of exactly 1e-9 x 2 is zero: semi-definite
        ([[2.0, 0.0], [0.0, -2e-9]], 1, False),  # -tol is still >= -tol: positive semi-definite
        ([[-2.0, 0.0], [0.0, 2e-9]], -1, False),  # +tol is still <= tol: negative semi-definite
    ],
)
def test_an_eigenvalue_exactly_at_the_tolerance_counts_as_zero(
    weight: list[list[float]], sign: int, definite: bool
) -> None:
    """tol = 1e-9 max |eigenvalue| (here 2e-9, exact for a diagonal weight): |eigenvalue| <= tol is a
    zero eigenvalue, so the weight is semi-definite, with the sign of the other one."""
    _, s, eig, lam, is_definite = _check_weight("w", weight, 2)
    assert (s, is_definite, lam) == (sign, definite, 2.0)
    assert sorted(abs(v) for v in eig) == [2e-9, 2.0]


def test_two_agents_and_no_edge_are_disconnected() -> None:
    """The smallest network that can be disconnected is refused as such (not by Assumption 1)."""
    doc: dict[str, Any] = {
        "name": "two", "dimension": 2, "agents": ["a", "b"], "edges": [],
        "protocol": {"saturation": 0.5, "rho": 0.9, "delta": 1.0, "beta": 1.0, "theta": 0.5, "psi0": 0.5},
        "horizon": 1.0,
    }  # fmt: skip
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "t.yaml")
    assert str(info.value) == "t.yaml: network is disconnected: agent(s) b not reachable from agent a"
    one = {**doc, "agents": ["a"]}
    assert topology_from_document(one, "t.yaml").n == 1  # a lone agent is connected
