"""Random structurally balanced matrix-weighted networks (for benchmarks and tests).

A random spanning tree (so the network is connected) plus uniformly drawn extra edges up to
the requested mean degree. Every weight is a random definite matrix ``Q diag(l) Q^T`` with
``l`` uniform in ``[lo, hi]``, signed ``sigma_i sigma_j`` for a random gauge, so the network is
balanced by construction and Assumption 1 holds (definite edges span it).
"""

from __future__ import annotations

import numpy as np

from etswarm.bus.data import JSONValue
from etswarm.topology.model import Document


def random_network_document(
    n: int,
    *,
    seed: int = 0,
    dimension: int = 3,
    mean_degree: float = 4.0,
    eig_range: tuple[float, float] = (1.0, 5.0),
    horizon: float = 2.0,
    gain: str = "local",
) -> Document:
    """A topology document (the YAML format as a dict) for a random balanced network."""
    if n < 2:
        raise ValueError("a random network needs at least 2 agents")
    rng = np.random.default_rng(seed)
    sigma = rng.choice([-1, 1], size=n)
    sigma[0] = 1
    pairs: set[tuple[int, int]] = set()
    order = rng.permutation(n)
    for k in range(1, n):
        parent = order[rng.integers(0, k)]
        child = order[k]
        pairs.add((min(parent, child), max(parent, child)))
    target = min(round(mean_degree * n / 2), n * (n - 1) // 2)
    while len(pairs) < target:
        i, j = rng.integers(0, n, size=2)
        if i != j:
            pairs.add((min(i, j), max(i, j)))
    agents: list[JSONValue] = [str(k + 1) for k in range(n)]
    edges: list[JSONValue] = []
    for i, j in sorted(pairs):
        q, _ = np.linalg.qr(rng.standard_normal((dimension, dimension)))
        lam = rng.uniform(*eig_range, size=dimension)
        w = (q * lam) @ q.T
        w = 0.5 * (w + w.T) * (sigma[i] * sigma[j])
        edges.append({"between": [agents[i], agents[j]], "weight": w.round(6).tolist()})
    doc: Document = {
        "name": f"random-{n}-{seed}",
        "dimension": dimension,
        "agents": agents,
        "edges": edges,
        "protocol": {
            "saturation": 0.5,
            "rho": 0.9,
            "delta": 1.0,
            "beta": 1.0,
            "theta": 0.5,
            "psi0": 0.5,
            "gain": gain,
        },
        "horizon": horizon,
    }
    return doc
