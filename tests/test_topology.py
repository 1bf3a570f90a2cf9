"""Topology loading, the paper's examples, and every bad input named on one line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings

from etswarm.topology import TopologyError, load_topology
from etswarm.topology.load import topology_from_document
from tests.helpers import dump, paper_doc
from tests.strategies import balanced_documents

pytestmark = pytest.mark.pure

PAPER_VARPI = [6620, 10212, 6355, 3880, 7144]
PAPER_OMEGA = [10004, 10212, 6355, 3880, 13027]


def test_paper_gains_match_the_printed_values() -> None:
    """varpi (Theorem 1) and omega (Theorem 3) agree with the paper's numbers within 0.1%."""
    np.testing.assert_allclose(load_topology("paper-g1").gains, PAPER_VARPI, rtol=1e-3)
    np.testing.assert_allclose(load_topology("paper-g1-leader").gains, PAPER_OMEGA, rtol=1e-3)


def test_paper_bipartition_is_found() -> None:
    """G1 splits into V1 = {1, 2, 5} and V2 = {3, 4}; the inputs sit on the +1 side."""
    t = load_topology("paper-g1-leader")
    assert t.sigma.tolist() == [1, 1, -1, -1, 1]
    assert t.input_sigma.tolist() == [1, 1]
    assert t.consensus_target().tolist() == [0.2, 0.4, 0.6]


def test_a12_is_stored_symmetric() -> None:
    """The paper's 1.641 / 1.64 misprint is stored as a symmetric 1.64."""
    e = load_topology("paper-g1").edges[0]
    assert e.weight[0, 1] == e.weight[1, 0] == 1.64


def test_local_gain_is_tighter_than_the_paper_gain() -> None:
    """The neighbourhood gain never exceeds the paper's (|N_i| + 1 <= n) and is smaller here."""
    for name in ("paper-g1", "paper-g1-leader"):
        paper = load_topology(name).gains
        local = load_topology(name, {"gain": "local"}).gains
        assert np.all(local < paper)


@settings(max_examples=40, deadline=None)
@given(balanced_documents())
def test_local_gain_bounds_the_proofs_error_term(doc: dict[str, Any]) -> None:
    """sum_i ||phi_i||^2 <= sum_i varpi_i^local ||e_i||^2 for any errors e (the proof's key step)."""
    doc["protocol"]["gain"] = "local"
    t = topology_from_document(doc, "random")
    rng = np.random.default_rng(len(t.edges))
    d = t.dimension
    for _ in range(20):
        e = rng.standard_normal((t.n, d)) * rng.uniform(0.0, 2.0, size=(t.n, 1))
        phi = np.zeros((t.n, d))
        for edge in t.edges:
            a = edge.abs_weight
            phi[edge.i] += a @ (edge.sign * e[edge.j] - e[edge.i])
            phi[edge.j] += a @ (edge.sign * e[edge.i] - e[edge.j])
        lhs = float(np.sum(phi * phi))
        rhs = float(np.sum(t.gains * np.sum(e * e, axis=1)))
        assert lhs <= rhs * (1 + 1e-12)


@settings(max_examples=30, deadline=None)
@given(balanced_documents())
def test_generated_networks_are_balanced_with_their_gauge(doc: dict[str, Any]) -> None:
    """Every generated network passes the checks and D* A D* = |A| on every edge."""
    t = topology_from_document(doc, "random")
    for e in t.edges:
        assert t.sigma[e.i] * t.sigma[e.j] == e.sign


def _err(doc: dict[str, Any], **overrides: Any) -> str:
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "bad.yaml", overrides or None)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _edge(doc: dict[str, Any], k: int) -> dict[str, Any]:
    edge: dict[str, Any] = doc["edges"][k]
    return edge


def test_wrong_shape_names_the_edge() -> None:
    """A 2x3 weight in a d = 3 network names the edge and the shape."""
    doc = paper_doc()
    _edge(doc, 1)["weight"] = [[1, 0, 0], [0, 1, 0]]
    assert "edge 2-3: weight must be 3x3, got 2x3" in _err(doc)


def test_non_finite_entry_names_the_edge() -> None:
    """A NaN entry in a weight names the edge."""
    doc = paper_doc()
    _edge(doc, 0)["weight"][0][0] = float("nan")
    assert "edge 1-2: weight has a non-finite entry" in _err(doc)


def test_asymmetric_weight_names_the_edge() -> None:
    """A weight with A != A^T beyond 1e-9 relative names the edge."""
    doc = paper_doc()
    _edge(doc, 2)["weight"][0][1] = -1.4
    assert "edge 1-5: weight is not symmetric" in _err(doc)


def test_tiny_asymmetry_within_tolerance_is_accepted() -> None:
    """Asymmetry below the relative tolerance 1e-9 is rounding, not an error: the weight is taken,
    stored as its symmetric part, with the sign and gains of the symmetric file."""
    doc = paper_doc()
    assert _edge(doc, 2)["weight"][0][1] == _edge(doc, 2)["weight"][1][0] == -1.51
    _edge(doc, 2)["weight"][0][1] = -1.51 + 1e-12
    t = topology_from_document(doc, "ok.yaml")
    w = t.edges[2].weight
    assert w[0, 1] == w[1, 0] == 0.5 * ((-1.51 + 1e-12) + -1.51)
    assert np.array_equal(w, w.T) and t.edges[2].sign == 1
    np.testing.assert_allclose(t.gains, load_topology("paper-g1").gains, rtol=1e-9)


def test_indefinite_weight_gives_its_eigenvalues() -> None:
    """An indefinite weight is refused with its eigenvalues in the message."""
    doc = paper_doc()
    _edge(doc, 0)["weight"] = [[1, 0, 0], [0, -1, 0], [0, 0, 2]]
    msg = _err(doc)
    assert "edge 1-2: weight is indefinite (eigenvalues -1, 1, 2)" in msg


def test_self_loop_is_rejected() -> None:
    """An edge from an agent to itself is refused."""
    doc = paper_doc()
    _edge(doc, 0)["between"] = ["3", "3"]
    assert "edge 3-3: self-loop" in _err(doc)


def test_duplicate_edge_is_rejected() -> None:
    """The same pair listed twice (in either order) is refused, naming both spellings."""
    doc = paper_doc()
    doc["edges"].append({"between": ["2", "1"], "weight": _edge(doc, 0)["weight"]})
    assert "edge 2-1: duplicate edge (already given as 1-2)" in _err(doc)


def test_unknown_agent_is_named() -> None:
    """An edge to an agent not in the list names that agent."""
    doc = paper_doc()
    _edge(doc, 3)["between"] = ["2", "9"]
    assert "edge 2-9: unknown agent '9'" in _err(doc)


def test_disconnected_network_names_the_unreachable_agents() -> None:
    """A network in two pieces names the agents cut off from the first."""
    doc = paper_doc()
    doc["agents"].append("6")
    assert "network is disconnected: agent(s) 6 not reachable from agent 1" in _err(doc)


def test_structural_imbalance_names_an_odd_cycle() -> None:
    """Flipping A_25 to negative makes the triangle 1-2-5 carry one negative edge."""
    doc = paper_doc()
    _edge(doc, 3)["weight"] = [[-v for v in row] for row in _edge(doc, 3)["weight"]]
    msg = _err(doc)
    assert "structurally imbalanced: cycle" in msg and "odd number of negative edges" in msg
    cycle = msg.split("cycle ")[1].split(" ")[0].split("-")
    assert cycle[0] == cycle[-1] and set(cycle) >= {"2", "5"}


def test_assumption1_violation_is_detected() -> None:
    """Two agents joined only by a rank-1 weight leave a direction free: null space too big."""
    doc = {
        "name": "weak",
        "dimension": 2,
        "agents": ["a", "b"],
        "edges": [{"between": ["a", "b"], "weight": [[1.0, 0.0], [0.0, 0.0]]}],
        "protocol": paper_doc()["protocol"],
        "horizon": 1.0,
    }
    assert "Assumption 1 violated: null(D* L D*) has dimension 3, not d = 2" in _err(doc)


def test_assumption2_needs_positive_definite_input_weights() -> None:
    """A rank-1 sum of input weights violates Assumption 2, with its eigenvalues."""
    doc = paper_doc(leader=True)
    doc["input_edges"] = doc["input_edges"][:1]
    doc["inputs"] = {"w1": doc["inputs"]["w1"]}
    doc["input_edges"][0]["weight"] = [[1.0, 0, 0], [0, 0, 0], [0, 0, 0]]
    assert "Assumption 2 violated: sum of |B_il| is not positive definite" in _err(doc)


def test_assumption2_needs_one_leader_value() -> None:
    """Inputs that differ after the gauge violate the paper's homogeneous leader value."""
    doc = paper_doc(leader=True)
    doc["inputs"]["w2"] = [0.1, 0.4, 0.6]
    assert "Assumption 2 violated: inputs w1 and w2 differ after the gauge" in _err(doc)


def test_input_edges_enter_the_balance_check() -> None:
    """w1 pulling agents 1 (in V1) and 3 (in V2) both positively closes an odd cycle in G-bar."""
    doc = paper_doc(leader=True)
    doc["input_edges"].append({"agent": "3", "input": "w1", "weight": doc["input_edges"][0]["weight"]})
    msg = _err(doc)
    assert "structurally imbalanced: cycle" in msg and "w1" in msg


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("rho", 1.0, "protocol.rho = 1 must be in [0, 1)"),
        ("rho", -0.1, "protocol.rho = -0.1 must be in [0, 1)"),
        ("delta", 1.5, "protocol.delta = 1.5 must be in [0, 1]"),
        ("beta", 0.0, "protocol.beta = 0 must be > 0"),
        ("psi0", 0.0, "protocol.psi0 = 0 must be > 0"),
        ("saturation", -1.0, "protocol.saturation = -1 must be > 0"),
        ("delta", 0.0, "protocol.theta = 0.5 must exceed (1 - delta)/beta = 1"),
    ],
)
def test_parameters_outside_the_papers_conditions(key: str, value: float, expected: str) -> None:
    """Each of the paper's parameter conditions is enforced with a message naming it."""
    assert expected in _err(paper_doc(), **{key: value})


def test_schema_errors_name_the_field() -> None:
    """A missing field is named by its path in the document."""
    doc = paper_doc()
    del doc["protocol"]["rho"]
    assert "protocol.rho: Field required" in _err(doc)


def test_unknown_file_or_name(tmp_path: Path) -> None:
    """A path that is neither a file nor a built-in name is refused."""
    with pytest.raises(TopologyError, match="no such file or built-in topology"):
        load_topology(str(tmp_path / "missing.yaml"))


def test_load_by_path_round_trips_the_builtin(tmp_path: Path) -> None:
    """A file written from the built-in document loads to the same network."""
    path = tmp_path / "g1.yaml"
    path.write_text(dump(paper_doc()))
    a, b = load_topology(str(path)), load_topology("paper-g1")
    assert a.agents == b.agents and np.array_equal(a.gains, b.gains)


def test_invalid_yaml_is_one_line(tmp_path: Path) -> None:
    """Unparseable YAML is a one-line error, not a traceback."""
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(TopologyError, match="not valid YAML"):
        load_topology(str(path))
