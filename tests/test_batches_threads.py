"""Safe batches in the threads layer (issue 28): the virtual-clock coordinator, agents and recorder
over a MemoryBus grant rounds by the agents' bounds and give the sequential exact clock's run bit
for bit, on 200 drawn networks and fault plans."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etswarm.coordinator.launch import links_of
from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.faults.parse import parse_fault_plan
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.strategies import balanced_documents, fault_plans
from tests.swarm_threads import run_in_threads

pytestmark = [pytest.mark.threads, pytest.mark.slow]
T_END = 1.0


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_drawn_networks_and_fault_plans_run_in_rounds_bit_for_bit(
    data: st.DataObject, tmp_path: Path
) -> None:
    """Up to eight agents, drops, delays, partitions and a crash: the threads' rounds give simulate's
    trigger times, final states, links and crashes, and the recorder verifies every broadcast."""
    net = tmp_path / "net.yaml"
    net.write_text(yaml.safe_dump(data.draw(balanced_documents(max_agents=8))))
    topo = load_topology(str(net))
    doc = data.draw(fault_plans(topo.agents, T_END))
    plan = parse_fault_plan(doc, agents=topo.agents, horizon=T_END, clock="virtual")
    x0 = initial_states(topo, 0)
    exact = simulate(topo, x0, T_END, faults=plan, crashes=plan.crashes)
    outcome, _, verification = run_in_threads(topo, x0, T_END, tmp_path / "rec.mcap", faults=plan)
    assert verification is not None and verification["ok"]
    virtual = build_summary(topo, "virtual", T_END, outcome.reports, links=links_of(topo, outcome))
    expected = build_summary(topo, "exact", T_END, exact.reports, links=exact.links)
    for key in ("trigger_times", "final_state", "links", "crashed", "broadcasts"):
        assert virtual[key] == expected[key], key
    assert sum(outcome.round_sizes) == sum(r.broadcasts for r in exact.reports) - topo.n + len(
        exact.delayed_applied) + len(exact.stale) + len(plan.crashes)  # fmt: skip
