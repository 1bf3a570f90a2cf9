"""Assumption 1's tolerance at work: a direction held by a weight of 1e-9 counts as free."""

from __future__ import annotations

import numpy as np
import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import gauged_laplacian
from etswarm.topology.load import topology_from_document

pytestmark = pytest.mark.pure


def test_a_direction_held_by_rounding_alone_is_free() -> None:
    """Two agents joined by diag(1, 1e-9), semi-definite at the edge's tolerance: D* L D* has the
    eigenvalue 2e-9, under its tolerance 1e-9 lam_max n = 4e-9, so the kernel has dimension 3 and
    Assumption 1 fails; diag(1, 1e-6) holds y and passes."""

    def doc(eps: float) -> dict[str, object]:
        return {"name": "p", "dimension": 2, "agents": ["a", "b"],
                "edges": [{"between": ["a", "b"], "weight": [[1.0, 0.0], [0.0, eps]]}],
                "protocol": {"saturation": 0.5, "rho": 0.9, "delta": 1.0, "beta": 1.0, "theta": 0.5,
                             "psi0": 0.5},
                "horizon": 1.0}  # fmt: skip

    with pytest.raises(TopologyError) as info:
        topology_from_document(doc(1e-9), "t.yaml")
    assert "Assumption 1 violated: null(D* L D*) has dimension 3, not d = 2" in str(info.value)
    t = topology_from_document(doc(1e-6), "t.yaml")
    eig = np.linalg.eigvalsh(gauged_laplacian(2, 2, t.edges))
    assert eig[2] == pytest.approx(2e-6, rel=1e-6) and t.edges[0].definite
