"""build_topology called directly (without the loader's size checks in front of it) still refuses
a dimension or an agent count over its limit, naming which."""

from __future__ import annotations

import pytest

from etswarm.topology import TopologyError
from etswarm.topology.checks import build_topology
from etswarm.topology.schema import TopologySpec
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure


def test_a_spec_over_the_dimension_limit_is_refused_by_build_topology() -> None:
    doc = paper_doc()
    doc["dimension"] = 65
    with pytest.raises(TopologyError) as info:
        build_topology(TopologySpec.model_validate(doc))
    assert str(info.value) == "dimension: dimension 65 is over the limit of 64"


def test_a_spec_over_the_agent_limit_is_refused_by_build_topology(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ETSWARM_MAX_AGENTS", "3")
    with pytest.raises(TopologyError) as info:
        build_topology(TopologySpec.model_validate(paper_doc()))
    assert str(info.value) == (
        "agents: 5 agents, over the limit of 3 (set ETSWARM_MAX_AGENTS to raise it, up to 1000000)"
    )
