"""topology/checks.py exactly: every refusal's whole line, each tolerance at its edge, the checked
data (signs, eigenvalues, gauge, Laplacian) against numpy, the odd cycle named in order."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import _balance, _check_weight, _cycle, _reachable, gauged_laplacian
from etswarm.topology.load import topology_from_document
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure

I3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def _refusal(doc: dict[str, Any]) -> str:
    with pytest.raises(TopologyError) as info:
        topology_from_document(doc, "t.yaml")
    msg = str(info.value)
    assert msg.startswith("t.yaml: ") and "\n" not in msg
    return msg.removeprefix("t.yaml: ")


def _pair(weight: list[list[float]], d: int = 2, **protocol: float) -> dict[str, Any]:
    p = {"saturation": 0.5, "rho": 0.9, "delta": 1.0, "beta": 1.0, "theta": 0.5, "psi0": 0.5, **protocol}
    return {"name": "p", "dimension": d, "agents": ["a", "b"],
            "edges": [{"between": ["a", "b"], "weight": weight}], "protocol": p, "horizon": 1.0}  # fmt: skip


def _edit(leader: bool = False, **changes: Any) -> dict[str, Any]:
    doc = paper_doc(leader)
    doc.update(changes)
    return doc


@pytest.mark.parametrize(
    ("make", "line"),
    [
        (lambda: _edit(agents=["1", "2", "3", "4", "1"]), "agent '1' is listed twice"),
        (lambda: _edit(agents=["1", "2", "3", "4", "5/6"]), None),  # a key chunk: its own message
        (lambda: _pair([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), "edge a-b: weight must be 2x2, got 3x2"),
        (lambda: _pair([[1.0, 0.0], [0.0]]), "edge a-b: weight must be 2x2, got 2x1/2"),
        (lambda: _pair([]), "edge a-b: weight must be 2x2, got 0x0"),
        (lambda: _pair([[1.0, math.inf], [0.0, 1.0]]), "edge a-b: weight has a non-finite entry"),
        (lambda: _pair([[2e40, 0.0], [0.0, 1.0]]),
         "edge a-b: weight entry of magnitude 2e+40 is over the limit 1e+40"),
        (lambda: _pair([[0.0, 0.0], [0.0, 0.0]]),
         "edge a-b: weight is the zero matrix (leave the edge out instead)"),
        (lambda: _pair([[1.0, 0.5], [0.25, 1.0]]),
         "edge a-b: weight is not symmetric (max |W - W^T| = 0.25)"),
        (lambda: _pair([[1.0, 0.0], [0.0, -2.0]]), "edge a-b: weight is indefinite (eigenvalues -2, 1)"),
        (lambda: {**_pair(I3[:2]), "edges": [{"between": ["a", "a"], "weight": [[1.0, 0.0], [0.0, 1.0]]}]},
         "edge a-a: self-loop"),
        (lambda: {**_pair(I3[:2]), "edges": [{"between": ["a", "q"], "weight": [[1.0, 0.0], [0.0, 1.0]]}]},
         "edge a-q: unknown agent 'q'"),
        (lambda: {**_pair(I3[:2]), "edges": [{"between": ["q", "a"], "weight": [[1.0, 0.0], [0.0, 1.0]]}]},
         "edge q-a: unknown agent 'q'"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]),
                  "edges": [{"between": ["a", "b"], "weight": [[1.0, 0.0], [0.0, 1.0]]},
                            {"between": ["b", "a"], "weight": [[1.0, 0.0], [0.0, 1.0]]}]},
         "edge b-a: duplicate edge (already given as a-b)"),
        (lambda: _pair([[1.0, 0.0], [0.0, 1.0]], theta=0.0, delta=1.0),
         "protocol.theta = 0 must exceed (1 - delta)/beta = 0"),
        (lambda: _pair([[1.0, 0.0], [0.0, 1.0]], saturation=2e40),
         "protocol.saturation = 2e+40 is over the magnitude limit 1e+40"),
        (lambda: _pair([[1.0, 0.0], [0.0, 1.0]], theta=math.inf), "protocol.theta must be finite"),
        (lambda: _pair([[1.0, 0.0], [0.0, 1.0]], psi0=math.inf), "protocol.psi0 must be finite"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]), "horizon": math.inf}, "horizon must be finite"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]), "horizon": 1000.5},
         "horizon 1000.5 s is over the limit of 1000 s "
         "(set ETSWARM_MAX_HORIZON to raise it, up to 1000000000)"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]), "agents": ["a", "b", "c", "d", "e", "f", "g", "h"]},
         "network is disconnected: agent(s) c, d, e, f, g, ... not reachable from agent a"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]), "agents": ["a", "b", "c", "d", "e", "f", "g"]},
         "network is disconnected: agent(s) c, d, e, f, g not reachable from agent a"),
        (lambda: {**_pair([[1.0, 0.0], [0.0, 1.0]]), "agents": ["a", "b", "c"]},
         "network is disconnected: agent(s) c not reachable from agent a"),
        (lambda: _pair([[1.0, 0.0], [0.0, 0.0]]),
         "Assumption 1 violated: null(D* L D*) has dimension 3, not d = 2 (the semi-definite weights leave a "
         "direction unconstrained)"),
    ],
)  # fmt: skip
def test_each_refusal_is_its_whole_line(make: Any, line: str | None) -> None:
    """The line names the item and the rule, word for word (the CLI prints it after the file)."""
    msg = _refusal(make())
    if line is not None:
        assert msg == line
    else:
        assert "cannot be used in a key expression" in msg


def _leader(**changes: Any) -> dict[str, Any]:
    doc = paper_doc(leader=True)
    doc.update(changes)
    return doc


def test_the_leader_follower_refusals_are_their_whole_lines() -> None:
    """Inputs: wrong length, non-finite, over the limit, unknown agent or input, duplicate, unused,
    Assumption 2 (eigenvalues of the sum, and two leader values that differ after the gauge)."""
    doc = _leader()
    assert doc["inputs"] == {"w1": [0.2, 0.4, 0.6], "w2": [0.2, 0.4, 0.6]}
    ie = doc["input_edges"]
    cases = [
        (_leader(inputs={"w1": [0.2, 0.4], "w2": [0.2, 0.4, 0.6]}), "input w1: must have 3 entries, got 2"),
        (_leader(inputs={"w1": [0.2, 0.4, math.nan], "w2": [0.2, 0.4, 0.6]}),
         "input w1: has a non-finite entry"),
        (_leader(inputs={"w1": [0.2, 0.4, 0.6], "w2": [0.2, 2e40, 0.6]}),
         "input w2: an entry is over the magnitude limit 1e+40"),
        (_leader(input_edges=[{**ie[0], "agent": "9"}, ie[1]]), "input edge w1->9: unknown agent '9'"),
        (_leader(input_edges=[{**ie[0], "input": "w9"}, ie[1]]), "input edge w9->1: unknown input 'w9'"),
        (_leader(input_edges=[ie[0], ie[0], ie[1]]), "input edge w1->1: duplicate input edge"),
        (_leader(input_edges=[ie[0]]), "input w2: no input edge uses it"),
        (_leader(inputs={"w1": [0.2, 0.4, 0.6], "w2": [0.2, 0.4, 0.61]}),
         "Assumption 2 violated: inputs w1 and w2 differ after the gauge (the paper needs one common leader "
         "value w0)"),
        (_leader(inputs={"w1": [0.2, 0.4, 0.6]},
                 input_edges=[{**ie[0], "weight": [[1.0, 0, 0], [0, 0, 0], [0, 0, 0]]}]),
         "Assumption 2 violated: sum of |B_il| is not positive definite (eigenvalues 0, 0, 1)"),
    ]  # fmt: skip
    for doc, line in cases:
        assert _refusal(doc) == line


def test_leader_values_within_1e_12_are_one_value() -> None:
    """The inputs must agree after the gauge to 1e-12 (rounding): 1e-13 apart is one leader value."""
    doc = _leader(inputs={"w1": [0.2, 0.4, 0.6], "w2": [0.2, 0.4, 0.6 + 1e-13]})
    t = topology_from_document(doc, "t.yaml")
    assert t.consensus_target().tolist() == [0.2, 0.4, 0.6]


def test_the_symmetry_tolerance_is_relative_and_inclusive() -> None:
    """|W - W^T| <= 1e-9 max|W| is rounding (taken, symmetrised); just above is refused."""
    scale = 4.0
    tol = 1e-9 * scale  # |0 - tol| is tol exactly: at the tolerance
    t = topology_from_document(_pair([[scale, 0.0], [tol, 2.0]]), "t.yaml")
    assert t.edges[0].weight[0, 1] == t.edges[0].weight[1, 0] == 0.5 * tol
    bad = _pair([[scale, 0.0], [math.nextafter(tol, 1.0), 2.0]])
    assert _refusal(bad) == "edge a-b: weight is not symmetric (max |W - W^T| = 4e-09)"


@pytest.mark.parametrize(
    ("weight", "sign", "definite", "lam"),
    [
        ([[2.0, 0.0], [0.0, 3.0]], 1, True, 3.0),
        ([[-2.0, 0.0], [0.0, -3.0]], -1, True, 3.0),
        ([[2.0, 0.0], [0.0, 0.0]], 1, False, 2.0),  # semi-definite: its zero eigenvalue
        ([[-2.0, 0.0], [0.0, 0.0]], -1, False, 2.0),
        ([[2.0, 0.0], [0.0, -1e-10]], 1, False, 2.0),  # -1e-10 is within 1e-9 of the largest: zero
        ([[-2.0, 0.0], [0.0, 1e-10]], -1, False, 2.0),
        ([[2.0, 0.0], [0.0, 3e-9]], 1, True, 2.0),  # 3e-9 > 1e-9 x 2: a positive eigenvalue
    ],
)
def test_sign_definiteness_and_lambda_of_a_weight(weight: list[list[float]], sign: int, definite: bool,
                                                   lam: float) -> None:  # fmt: skip
    """sign +1 for positive (semi-)definite, -1 for negative; definite when no eigenvalue is within
    1e-9 (relative) of zero; lam = max |eigenvalue|; eigenvalues ascending."""
    w, s, eig, lam_got, definite_got = _check_weight("w", weight, 2)
    assert (s, definite_got, lam_got) == (sign, definite, lam)
    np.testing.assert_array_equal(w, np.array(weight))
    np.testing.assert_allclose(eig, np.sort(np.linalg.eigvalsh(np.array(weight))), rtol=1e-15)


def test_an_eigenvalue_just_past_the_tolerance_is_indefinite() -> None:
    """-3e-9 against a largest eigenvalue of 2 is beyond 1e-9 relative: indefinite, not semi-definite."""
    with pytest.raises(TopologyError, match=r"^w: weight is indefinite \(eigenvalues -3e-09, 2\)$"):
        _check_weight("w", [[2.0, 0.0], [0.0, -3e-9]], 2)


def test_the_gauged_laplacian_is_d_star_l_d_star() -> None:
    """gauged_laplacian(paper-g1) against the blocks written out: sum |A_ij| on the diagonal, -|A_ij| off."""
    t = topology_from_document(paper_doc(), "t.yaml")
    lap = gauged_laplacian(t.n, 3, t.edges)
    expected = np.zeros((15, 15))
    for e in t.edges:
        a = e.sign * e.weight
        i, j = 3 * e.i, 3 * e.j
        expected[i : i + 3, i : i + 3] += a
        expected[j : j + 3, j : j + 3] += a
        expected[i : i + 3, j : j + 3] -= a
        expected[j : j + 3, i : i + 3] -= a
    np.testing.assert_array_equal(lap, expected)
    ones = np.kron(np.ones((5, 1)), np.eye(3))  # range(1 (x) I_d) is in the kernel
    np.testing.assert_allclose(lap @ ones, 0.0, atol=1e-12)


def test_semi_definite_edges_that_still_pin_the_kernel_pass_assumption_1() -> None:
    """a-b definite, b-c and a-c rank-1 along x and y: the definite edge alone does not reach c, but
    together they pin null(D* L D*) to d = 2 dimensions: taken (the dense check)."""
    e1 = [[1.0, 0.0], [0.0, 0.0]]
    e2 = [[0.0, 0.0], [0.0, 1.0]]
    doc = {**_pair(e1), "agents": ["a", "b", "c"],
           "edges": [{"between": ["a", "b"], "weight": [[2.0, 0.0], [0.0, 1.0]]},
                     {"between": ["b", "c"], "weight": e1},
                     {"between": ["a", "c"], "weight": e2}]}  # fmt: skip
    t = topology_from_document(doc, "t.yaml")
    assert [e.definite for e in t.edges] == [True, False, False]
    doc["edges"][2]["weight"] = e1  # both along x: y of c is free
    assert _refusal(doc).startswith("Assumption 1 violated: null(D* L D*) has dimension 3, not d = 2")


def test_the_dense_check_is_limited_to_4096_states(monkeypatch: pytest.MonkeyPatch) -> None:
    """Semi-definite weights and n d over MAX_DENSE_STATES: refused naming the limit (at it: checked)."""
    import etswarm.topology.checks as checks

    doc = _pair([[1.0, 0.0], [0.0, 0.0]])
    monkeypatch.setattr(checks, "MAX_DENSE_STATES", 3)
    msg = _refusal(doc)
    assert msg == (
        "Assumption 1 cannot be checked: the definite weights do not span the network, and the dense "
        "spectrum of D* L D* is limited to n d = 3 states (this one has 4); make the weights of a spanning "
        "tree definite"
    )
    monkeypatch.setattr(checks, "MAX_DENSE_STATES", 4)
    assert _refusal(doc).startswith("Assumption 1 violated: null(D* L D*) has dimension 3")


def test_the_gauge_is_found_from_the_first_agent() -> None:
    """_balance: sigma by BFS from node 0 (+1), each link's sign carried; a second component starts at +1."""
    sigma = _balance(["a", "b", "c", "d", "e"], [(0, 1, -1), (1, 2, -1), (0, 3, 1)])
    assert sigma.tolist() == [1, -1, 1, 1, 1]


def test_an_odd_cycle_is_named_in_order_closing_on_itself() -> None:
    """A square a-b-c-d with one negative edge: the cycle is named walking the square, first = last."""
    labels = ["a", "b", "c", "d"]
    with pytest.raises(TopologyError) as info:
        _balance(labels, [(0, 1, 1), (1, 2, 1), (2, 3, 1), (3, 0, -1)])
    assert str(info.value) == (
        "network is structurally imbalanced: cycle d-a-b-c-d has an odd number of negative edges"
    )


def test_the_cycle_through_the_lowest_common_ancestor() -> None:
    """_cycle(parent, u, v): u up the tree to the common ancestor, then down to v."""
    parent = [-1, 0, 1, 0, 3]  # 0 - 1 - 2 and 0 - 3 - 4
    assert _cycle(parent, 2, 4) == [2, 1, 0, 3, 4]
    assert _cycle(parent, 4, 2) == [4, 3, 0, 1, 2]
    assert _cycle(parent, 2, 1) == [2, 1]
    assert _cycle([-1, 0, 0], 1, 2) == [1, 0, 2]


def test_reachable_follows_links_both_ways() -> None:
    """_reachable from node 0 over undirected pairs, however they are written."""
    assert _reachable(5, [(1, 0), (2, 1), (4, 3)]) == {0, 1, 2}
    assert _reachable(3, []) == {0}
    assert _reachable(4, [(3, 2), (0, 3)]) == {0, 2, 3}


def test_the_checked_paper_network() -> None:
    """paper-g1 checked: edges sorted (i < j), signs, definiteness, neighbours both ways, gauge."""
    t = topology_from_document(paper_doc(), "g1.yaml")
    assert [(e.i, e.j, e.sign, e.definite) for e in t.edges] == [
        (0, 1, 1, True), (1, 2, -1, True), (0, 4, 1, True), (1, 4, 1, True), (2, 3, 1, True), (3, 4, -1, True)
    ]  # fmt: skip
    assert [[j for j, _ in t.neighbours(i)] for i in range(5)] == [
        [1, 4],
        [0, 2, 4],
        [1, 3],
        [2, 4],
        [0, 1, 3],
    ]
    assert t.sigma.tolist() == [1, 1, -1, -1, 1] and t.input_sigma.tolist() == []
    assert t.source == "g1.yaml" and t.name == "paper-g1" and t.horizon == 6.0
    for e in t.edges:
        np.testing.assert_allclose(e.eigenvalues, np.linalg.eigvalsh(e.weight), rtol=1e-14)
        assert e.lam == pytest.approx(float(np.max(np.abs(e.eigenvalues))), rel=1e-15)
    lt = topology_from_document(paper_doc(leader=True), "g1l.yaml")
    assert [(e.agent, e.input, e.sign) for e in lt.input_edges] == [(0, 0, 1), (4, 1, 1)]
    assert lt.inputs == ("w1", "w2") and lt.input_sigma.tolist() == [1, 1]
    np.testing.assert_array_equal(lt.input_values, [[0.2, 0.4, 0.6], [0.2, 0.4, 0.6]])
