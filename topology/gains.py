"""The trigger gains varpi_i / omega_i (paper, Theorems 1 and 3) and the local variant.

``paper``: ``n (sum_j lam|A_ij| + sum_l lam|B_il|)^2 + n sum_j lam(|A_ij|)^2``.

``local``: the proof's Cauchy-Schwarz step bounds ``||phi_i||^2`` by a sum of |N_i| + 1 terms,
not n, and summing over i moves each neighbour's term to the neighbour's own gain, so
``(|N_i|+1) (sum_j lam|A_ij| + sum_l lam|B_il|)^2 + sum_j (|N_j|+1) lam(|A_ij|)^2`` keeps
``sum_i ||phi_i||^2 <= sum_i varpi_i ||e_i||^2`` and with it the whole proof (docs/gains.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from etswarm.topology.model import Edge, FloatArray, GainRule, InputEdge


def compute_gains(
    n: int,
    rule: GainRule,
    input_edges: Sequence[InputEdge],
    neighbours: Sequence[Sequence[tuple[int, Edge]]],
) -> FloatArray:
    """Gains for every agent, shape (n,); ``rule`` is ``"paper"`` or ``"local"``."""
    lam_in = np.zeros(n)
    for ie in input_edges:
        lam_in[ie.agent] += ie.lam
    degree = [len(nb) for nb in neighbours]
    gains = np.zeros(n)
    for i in range(n):
        lam_sum = sum(e.lam for _, e in neighbours[i]) + lam_in[i]
        if rule == "paper":
            gains[i] = n * lam_sum**2 + n * sum(e.lam**2 for _, e in neighbours[i])
        else:
            gains[i] = (degree[i] + 1) * lam_sum**2 + sum(
                (degree[j] + 1) * e.lam**2 for j, e in neighbours[i]
            )
    return gains
