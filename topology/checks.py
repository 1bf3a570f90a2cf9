"""Turn a validated spec into a checked :class:`Topology`, or raise a one-line TopologyError.

The rules, in the order they are checked (each names the offending agent, edge or parameter):

1. agent ids are unique; every edge joins two distinct known agents, at most once;
2. every weight is d x d, finite, symmetric (relative tolerance 1e-9), non-zero and
   positive or negative (semi-)definite (paper, section 2.2); an indefinite weight is
   reported with its eigenvalues;
3. the protocol satisfies the paper's conditions: saturation > 0, rho in [0, 1),
   delta in [0, 1], beta > 0, psi0 > 0, theta > (1 - delta) / beta;
4. the agents' network is connected;
5. it is structurally balanced (Definition 2), including the input nodes when there are
   leaders (Assumption 2); otherwise a cycle with an odd number of negative edges is named;
6. Assumption 1: null(D* L D*) = range(1_n (x) I_d);
7. Assumption 2 (leader-follower): sum_il |B_il| is positive definite and the inputs agree
   after the gauge (the paper's homogeneous w_l = w0);
8. the ``law:`` section names a law with its parameters, each within its conditions
   (:mod:`etswarm.topology.laws`; checked after the protocol and the horizon, which a grid's
   ``h`` is checked against).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from etswarm.bus.keys import check_chunk
from etswarm.topology.errors import TopologyError
from etswarm.topology.gains import compute_gains
from etswarm.topology.laws import LawError, LawSpec, check_grid, law_from_document
from etswarm.topology.limits import (
    HORIZON,
    MAX_DENSE_STATES,
    MAX_MAGNITUDE,
    check_agents,
    check_dimension,
    magnitude_ok,
)
from etswarm.topology.model import Edge, FloatArray, InputEdge, Protocol, Topology
from etswarm.topology.schema import TopologySpec

SYMMETRY_RTOL = 1e-9
EIG_RTOL = 1e-9


def _fmt(values: Sequence[float] | FloatArray) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


def _check_weight(
    label: str, raw: list[list[float]], d: int
) -> tuple[FloatArray, int, FloatArray, float, bool]:
    """Check one weight matrix; return (weight, sign, eigenvalues, lam(|W|), definite)."""
    rows = len(raw)
    cols = {len(r) for r in raw}
    if rows != d or cols != {d}:
        shape = f"{rows}x{'/'.join(str(c) for c in sorted(cols)) or 0}"
        raise TopologyError(f"{label}: weight must be {d}x{d}, got {shape}")
    w = np.array(raw, dtype=np.float64)
    if not np.all(np.isfinite(w)):
        raise TopologyError(f"{label}: weight has a non-finite entry")
    scale = float(np.max(np.abs(w)))
    if not magnitude_ok(scale):
        raise TopologyError(
            f"{label}: weight entry of magnitude {scale:.3g} is over the limit {MAX_MAGNITUDE:g}"
        )
    if scale == 0.0:
        raise TopologyError(f"{label}: weight is the zero matrix (leave the edge out instead)")
    asym = float(np.max(np.abs(w - w.T)))
    if asym > SYMMETRY_RTOL * scale:
        raise TopologyError(f"{label}: weight is not symmetric (max |W - W^T| = {asym:.3g})")
    w = 0.5 * (w + w.T)
    eig = np.asarray(np.linalg.eigvalsh(w), dtype=np.float64)
    tol = EIG_RTOL * float(np.max(np.abs(eig)))
    if eig[0] >= -tol:
        sign = 1
    elif eig[-1] <= tol:
        sign = -1
    else:
        raise TopologyError(f"{label}: weight is indefinite (eigenvalues {_fmt(eig)})")
    lam = float(np.max(np.abs(eig)))
    definite = bool(np.min(np.abs(eig)) > tol)
    return w, sign, eig, lam, definite


def _check_law(doc: object, horizon: float) -> LawSpec:
    """Rule 8: the ``law:`` section as a checked :class:`LawSpec` (None: the paper's law)."""
    try:
        law = law_from_document(doc)
        check_grid(law, horizon)
    except LawError as exc:
        raise TopologyError(str(exc)) from None
    return law


def _check_protocol(p: Protocol) -> None:
    if not p.saturation > 0:
        raise TopologyError(f"protocol.saturation = {p.saturation:g} must be > 0")
    if not 0 <= p.rho < 1:
        raise TopologyError(f"protocol.rho = {p.rho:g} must be in [0, 1)")
    if not 0 <= p.delta <= 1:
        raise TopologyError(f"protocol.delta = {p.delta:g} must be in [0, 1]")
    if not p.beta > 0:
        raise TopologyError(f"protocol.beta = {p.beta:g} must be > 0")
    if not p.psi0 > 0:
        raise TopologyError(f"protocol.psi0 = {p.psi0:g} must be > 0")
    bound = (1 - p.delta) / p.beta
    if not p.theta > bound:
        raise TopologyError(f"protocol.theta = {p.theta:g} must exceed (1 - delta)/beta = {bound:g}")
    for name in ("saturation", "rho", "delta", "beta", "theta", "psi0"):
        if not np.isfinite(getattr(p, name)):
            raise TopologyError(f"protocol.{name} must be finite")
        if not magnitude_ok(getattr(p, name)):
            raise TopologyError(
                f"protocol.{name} = {getattr(p, name):g} is over the magnitude limit {MAX_MAGNITUDE:g}"
            )


def _balance(labels: Sequence[str], links: Sequence[tuple[int, int, int]]) -> NDArray[np.int64]:
    """Gauge signs for every node by BFS from node 0; name an odd cycle if there is none.

    ``links`` are (u, v, sign) over node indices (agents first, then input nodes).
    """
    adj: list[list[tuple[int, int]]] = [[] for _ in labels]
    for u, v, s in links:
        adj[u].append((v, s))
        adj[v].append((u, s))
    sigma = np.zeros(len(labels), dtype=np.int64)
    parent = [-1] * len(labels)
    for root in range(len(labels)):
        if sigma[root] != 0:
            continue
        sigma[root] = 1
        queue = deque([root])
        while queue:
            u = queue.popleft()
            for v, s in adj[u]:
                if sigma[v] == 0:
                    sigma[v] = sigma[u] * s
                    parent[v] = u
                    queue.append(v)
                elif sigma[v] != sigma[u] * s:
                    cycle = _cycle(parent, u, v)
                    names = "-".join(labels[k] for k in [*cycle, cycle[0]])
                    raise TopologyError(
                        "network is structurally imbalanced: cycle "
                        f"{names} has an odd number of negative edges"
                    )
    return sigma


def _cycle(parent: list[int], u: int, v: int) -> list[int]:
    """The cycle closed by the non-tree link u-v: u, up the tree to the lca, down to v."""
    path_u = [u]
    while parent[path_u[-1]] != -1:
        path_u.append(parent[path_u[-1]])
    path_v = [v]
    while parent[path_v[-1]] != -1:
        path_v.append(parent[path_v[-1]])
    ancestors_u = set(path_u)
    lca = next(k for k in path_v if k in ancestors_u)
    up_u = path_u[: path_u.index(lca) + 1]
    up_v = path_v[: path_v.index(lca)]
    return [*up_u, *up_v[::-1]]


def _reachable(n: int, pairs: Sequence[tuple[int, int]]) -> set[int]:
    """The nodes reachable from node 0 over the undirected ``pairs``."""
    adj: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs:
        adj[i].append(j)
        adj[j].append(i)
    seen = {0}
    queue = deque([0])
    while queue:
        for v in adj[queue.popleft()]:
            if v not in seen:
                seen.add(v)
                queue.append(v)
    return seen


def _check_connected(agents: Sequence[str], edges: Sequence[Edge]) -> None:
    seen = _reachable(len(agents), [(e.i, e.j) for e in edges])
    missing = [agents[k] for k in range(len(agents)) if k not in seen]
    if missing:
        shown = ", ".join(missing[:5]) + (", ..." if len(missing) > 5 else "")
        raise TopologyError(f"network is disconnected: agent(s) {shown} not reachable from agent {agents[0]}")


def gauged_laplacian(n: int, d: int, edges: Sequence[Edge]) -> FloatArray:
    """D* L D*, shape (n d, n d): blocks sum_j |A_ij| on the diagonal, -|A_ij| off it."""
    lap = np.zeros((n * d, n * d))
    for e in edges:
        a = e.abs_weight
        si, sj = slice(e.i * d, (e.i + 1) * d), slice(e.j * d, (e.j + 1) * d)
        lap[si, si] += a
        lap[sj, sj] += a
        lap[si, sj] -= a
        lap[sj, si] -= a
    return lap


def _check_assumption1(n: int, d: int, edges: Sequence[Edge]) -> None:
    # Definite edges spanning the network already pin null(D* L D*) to range(1 (x) I_d), and that
    # test is linear in the edges; only networks that lean on semi-definite edges need the spectrum.
    if len(_reachable(n, [(e.i, e.j) for e in edges if e.definite])) == n:
        return
    if n * d > MAX_DENSE_STATES:
        raise TopologyError(
            f"Assumption 1 cannot be checked: the definite weights do not span the network, and the "
            f"dense spectrum of D* L D* is limited to n d = {MAX_DENSE_STATES} states (this one has "
            f"{n * d}); make the weights of a spanning tree definite"
        )
    eig = np.linalg.eigvalsh(gauged_laplacian(n, d, edges))
    tol = EIG_RTOL * max(float(eig[-1]), 1.0) * n
    nullity = int(np.sum(eig < tol))
    if nullity != d:
        raise TopologyError(
            f"Assumption 1 violated: null(D* L D*) has dimension {nullity}, not d = {d} "
            "(the semi-definite weights leave a direction unconstrained)"
        )


def build_topology(spec: TopologySpec, source: str = "") -> Topology:
    """Check ``spec`` against the rules at the top of this module and build the Topology."""
    d = spec.dimension
    agents = tuple(spec.agents)
    check_dimension("dimension", d)
    check_agents("agents", len(agents))
    index: dict[str, int] = {}
    for k, a in enumerate(agents):
        try:
            check_chunk("agent id", a)
        except ValueError as exc:
            raise TopologyError(str(exc)) from None
        if a in index:
            raise TopologyError(f"agent '{a}' is listed twice")
        index[a] = k

    edges: list[Edge] = []
    seen_pairs: dict[frozenset[str], str] = {}
    for es in spec.edges:
        a, b = es.between
        label = f"edge {a}-{b}"
        for x in (a, b):
            if x not in index:
                raise TopologyError(f"{label}: unknown agent '{x}'")
        if a == b:
            raise TopologyError(f"{label}: self-loop")
        key = frozenset((a, b))
        if key in seen_pairs:
            raise TopologyError(f"{label}: duplicate edge (already given as {seen_pairs[key]})")
        seen_pairs[key] = f"{a}-{b}"
        w, sign, eig, lam, definite = _check_weight(label, es.weight, d)
        i, j = sorted((index[a], index[b]))
        edges.append(Edge(i, j, w, sign, eig, lam, definite))

    inputs = tuple(spec.inputs)
    input_values = np.zeros((len(inputs), d))
    for k, (name, value) in enumerate(spec.inputs.items()):
        if len(value) != d:
            raise TopologyError(f"input {name}: must have {d} entries, got {len(value)}")
        if not all(np.isfinite(value)):
            raise TopologyError(f"input {name}: has a non-finite entry")
        if not all(magnitude_ok(v) for v in value):
            raise TopologyError(f"input {name}: an entry is over the magnitude limit {MAX_MAGNITUDE:g}")
        input_values[k] = value
    input_edges: list[InputEdge] = []
    seen_inputs: set[tuple[str, str]] = set()
    for ie in spec.input_edges:
        label = f"input edge {ie.input}->{ie.agent}"
        if ie.agent not in index:
            raise TopologyError(f"{label}: unknown agent '{ie.agent}'")
        if ie.input not in spec.inputs:
            raise TopologyError(f"{label}: unknown input '{ie.input}'")
        if (ie.agent, ie.input) in seen_inputs:
            raise TopologyError(f"{label}: duplicate input edge")
        seen_inputs.add((ie.agent, ie.input))
        w, sign, eig, lam, definite = _check_weight(label, ie.weight, d)
        input_edges.append(InputEdge(index[ie.agent], inputs.index(ie.input), w, sign, eig, lam, definite))
    unused = [name for name in inputs if all(inputs[e.input] != name for e in input_edges)]
    if unused:
        raise TopologyError(f"input {unused[0]}: no input edge uses it")

    p = spec.protocol
    protocol = Protocol(p.saturation, p.rho, p.delta, p.beta, p.theta, p.psi0, p.gain)
    _check_protocol(protocol)
    if not np.isfinite(spec.horizon):
        raise TopologyError("horizon must be finite")
    if spec.horizon > HORIZON.value():
        raise TopologyError(
            f"horizon {spec.horizon:g} s is over the limit of {HORIZON.value():g} s ({HORIZON.hint()})"
        )
    law = _check_law(spec.law, float(spec.horizon))

    n = len(agents)
    if n > 1:
        _check_connected(agents, edges)
    labels = [*agents, *inputs]
    links = [(e.i, e.j, e.sign) for e in edges]
    links += [(e.agent, n + e.input, e.sign) for e in input_edges]
    sigma_all = _balance(labels, links)
    sigma = np.asarray(sigma_all[:n], dtype=np.int64)
    input_sigma = np.asarray(sigma_all[n:], dtype=np.int64)
    _check_assumption1(n, d, edges)

    if input_edges:
        total = sum(e.abs_weight for e in input_edges)
        eig = np.asarray(np.linalg.eigvalsh(total), dtype=np.float64)
        if not eig[0] > EIG_RTOL * float(np.max(np.abs(eig))):
            raise TopologyError(
                f"Assumption 2 violated: sum of |B_il| is not positive definite (eigenvalues {_fmt(eig)})"
            )
        gauged = input_sigma[:, None] * input_values
        for k in range(1, len(inputs)):
            if not np.allclose(gauged[k], gauged[0], rtol=1e-12, atol=1e-12):
                raise TopologyError(
                    f"Assumption 2 violated: inputs {inputs[0]} and {inputs[k]} differ after the "
                    "gauge (the paper needs one common leader value w0)"
                )

    neighbours: list[list[tuple[int, Edge]]] = [[] for _ in agents]
    for e in edges:
        neighbours[e.i].append((e.j, e))
        neighbours[e.j].append((e.i, e))
    gains = compute_gains(n, protocol.gain, input_edges, neighbours)
    return Topology(
        name=spec.name,
        dimension=d,
        agents=agents,
        edges=tuple(edges),
        inputs=inputs,
        input_values=input_values,
        input_edges=tuple(input_edges),
        protocol=protocol,
        horizon=float(spec.horizon),
        sigma=sigma,
        input_sigma=input_sigma,
        gains=gains,
        source=source,
        law=law,
        _neighbours=tuple(tuple(nb) for nb in neighbours),
    )
