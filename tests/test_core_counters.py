"""The agent core's counters and flags, each pinned to its value after every step."""

from __future__ import annotations

import pytest

from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore
from etswarm.topology import load_topology

pytestmark = pytest.mark.pure

PAPER = load_topology("paper-g1", {"horizon": 2.0})


def _begun() -> AgentCore:
    core = AgentCore(agent_config(PAPER, 0))
    core.start([0.5, -0.5, 0.2])
    for j in core.config.neighbours:
        core.receive(0.0, j, 1, [-0.5, 0.5, -0.2])
    core.begin()
    return core


def test_each_psi_restart_is_counted() -> None:
    """restart_psi three times: psi_restarts counts 1, 2, 3, and the report carries 3."""
    core = _begun()
    for k in (1, 2, 3):
        core.restart_psi()
        assert core.psi_restarts == k
    assert core.finish(1.0).psi_restarts == 3


def test_running_is_false_before_begin_and_after_finish() -> None:
    """running is a bool: False before begin, True between begin and finish, False after."""
    core = AgentCore(agent_config(PAPER, 0))
    core.start([0.5, -0.5, 0.2])
    assert core.running is False
    core.begin()
    assert core.running is True
    core.finish(1.0)
    assert core.running is False


def test_before_begin_the_agent_holds_still_as_time_passes() -> None:
    """Rule 1: until begin() the input is zero and the agent does not move, even when a copy is
    applied later than t = 0; nothing has been saturated, so saturated_until stays 0."""
    core = AgentCore(agent_config(PAPER, 0))
    core.start([0.01, -0.02, 0.03])
    assert core.u_hat == (0.0, 0.0, 0.0) and core.x == (0.01, -0.02, 0.03)
    core.receive(0.5, "2", 1, [0.01, -0.02, 0.03])
    assert core.x == (0.01, -0.02, 0.03) and core.t_ref == 0.5
    core.receive(0.5, "5", 1, [0.02, -0.02, 0.03])
    core.begin()
    assert all(abs(u) < 0.5 for u in core.u_hat)  # unsaturated from the start
    assert core.finish(1.0).saturated_until == 0.0


def test_before_begin_there_is_no_trigger_instant_either() -> None:
    """next_event_time_of_law() is math.inf until the agent moves (never None)."""
    core = AgentCore(agent_config(PAPER, 0))
    core.start([0.5, -0.5, 0.2])
    assert core.next_event_time_of_law() == float("inf") and core.next_event_time == float("inf")
