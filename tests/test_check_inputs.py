"""Assumption 2 at its edges: a sum of input weights singular in one direction, or with its least
eigenvalue exactly at the tolerance; leader values that differ by 1e-9; a leader with a zero entry."""

from __future__ import annotations

from typing import Any

import pytest

from etswarm.topology import TopologyError
from etswarm.topology.load import topology_from_document
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure


def _one_input(weight: list[list[float]]) -> dict[str, Any]:
    doc = paper_doc(leader=True)
    doc["inputs"] = {"w1": doc["inputs"]["w1"]}
    doc["input_edges"] = [{**doc["input_edges"][0], "weight": weight}]
    return doc


def _refusal(doc: dict[str, Any]) -> str:
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "t.yaml")
    return str(info.value).removeprefix("t.yaml: ")


@pytest.mark.parametrize(
    ("weight", "eigenvalues"),
    [
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], "0, 1, 1"),  # rank 2: one direction unpinned
        ([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2e-9]], "2e-09, 2, 2"),  # least = 1e-9 x 2: zero
    ],
)
def test_a_sum_of_input_weights_that_is_not_definite_is_refused(
    weight: list[list[float]], eigenvalues: str
) -> None:
    """sum |B_il| must be positive definite: its least eigenvalue above 1e-9 of its largest."""
    assert _refusal(_one_input(weight)) == (
        f"Assumption 2 violated: sum of |B_il| is not positive definite (eigenvalues {eigenvalues})"
    )


def test_a_sum_just_above_the_tolerance_is_definite() -> None:
    t = topology_from_document(_one_input([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3e-9]]), "t.yaml")
    assert t.leader_follower


def test_leader_values_that_differ_by_1e_9_are_two_values() -> None:
    """Agreement is to 1e-12 (absolute and relative): 1e-9 apart is not one leader value."""
    doc = paper_doc(leader=True)
    doc["inputs"]["w2"] = [0.2, 0.4, 0.6 + 1e-9]
    assert _refusal(doc).startswith("Assumption 2 violated: inputs w1 and w2 differ after the gauge")


def test_a_leader_value_with_a_zero_entry() -> None:
    """w1 = w2 = (0, 0.4, 0.6): one leader value, zero entry and all."""
    doc = paper_doc(leader=True)
    doc["inputs"] = {"w1": [0.0, 0.4, 0.6], "w2": [0.0, 0.4, 0.6]}
    assert topology_from_document(doc, "t.yaml").consensus_target().tolist() == [0.0, 0.4, 0.6]
