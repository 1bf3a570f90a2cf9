"""build_topology names what it refuses, word for word, and keeps what it checked: the limits'
labels, an agent id that cannot be a key chunk, an input edge's weight, the horizon at its limit,
a second leader on the other side of the gauge, the input edges' spectra, the default source."""

from __future__ import annotations

from typing import Any

import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import build_topology
from etswarm.topology.load import topology_from_document
from etswarm.topology.schema import TopologySpec
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure


def _refusal(doc: dict[str, Any]) -> str:
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "t.yaml")
    return str(info.value)


def test_the_limits_name_what_is_over_them(monkeypatch: pytest.MonkeyPatch) -> None:
    """The dimension and the number of agents are named in their limits' lines."""
    doc = paper_doc()
    doc["dimension"] = 65
    assert _refusal(doc) == "t.yaml: dimension 65 is over the limit of 64"
    monkeypatch.setenv("ETSWARM_MAX_AGENTS", "3")
    assert _refusal(paper_doc()) == (
        "t.yaml: 5 agents, over the limit of 3 (set ETSWARM_MAX_AGENTS to raise it, up to 1000000)"
    )


def test_an_agent_id_that_is_no_key_chunk_is_named_as_an_agent_id() -> None:
    doc = paper_doc()
    doc["agents"][4] = "5/6"
    assert _refusal(doc).startswith("t.yaml: agent id '5/6' cannot be used in a key expression")


def test_an_input_edges_weight_is_named_by_the_input_edge() -> None:
    doc = paper_doc(leader=True)
    doc["input_edges"][0]["weight"][0][1] = 5.0
    assert _refusal(doc) == "t.yaml: input edge w1->1: weight is not symmetric (max |W - W^T| = 7.21)"


def test_the_horizon_at_its_limit_is_taken() -> None:
    """1000 s is the limit itself, not over it."""
    doc = paper_doc()
    doc["horizon"] = 1000.0
    assert topology_from_document(doc, "t.yaml").horizon == 1000.0


def test_a_second_leader_on_the_other_side_of_the_gauge() -> None:
    """w2 = -w1 pulling agent 3 (sigma -1) is the same leader after the gauge: taken, input_sigma
    (+1, -1), consensus target w1."""
    doc = paper_doc(leader=True)
    doc["inputs"]["w2"] = [-0.2, -0.4, -0.6]
    doc["input_edges"][1]["agent"] = "3"
    t = topology_from_document(doc, "t.yaml")
    assert t.input_sigma.tolist() == [1, -1] and t.consensus_target().tolist() == [0.2, 0.4, 0.6]
    assert [(e.agent, e.input) for e in t.input_edges] == [(0, 0), (2, 1)]


def test_the_input_edges_keep_their_spectra() -> None:
    """Each input edge carries its eigenvalues, lam and definiteness (the check report prints them)."""
    t = topology_from_document(paper_doc(leader=True), "t.yaml")
    got = [(e.eigenvalues.round(6).tolist(), e.definite, round(e.lam, 6)) for e in t.input_edges]
    assert got == [
        ([0.005251, 3.42831, 9.776439], True, 9.776439),
        ([8.387035, 9.481879, 14.781087], True, 14.781087),
    ]


def test_a_topology_built_without_a_source_has_none() -> None:
    """build_topology's source defaults to the empty string (no file)."""
    t = build_topology(TopologySpec.model_validate(paper_doc()))
    assert t.source == "" and t.name == "paper-g1"
