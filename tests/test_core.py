"""The sans-io agent core: two cores joined by a fake link, and the rules it enforces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etswarm.agents.config import AgentConfig, agent_config
from etswarm.agents.core import AgentCore, Broadcast, ProtocolViolation
from etswarm.topology import load_topology

pytestmark = pytest.mark.pure

TWO = {
    "name": "pair",
    "dimension": 2,
    "agents": ["a", "b"],
    "edges": [{"between": ["a", "b"], "weight": [[-2.0, 0.5], [0.5, -3.0]]}],
    "protocol": {"saturation": 0.5, "rho": 0.9, "delta": 1.0, "beta": 1.0, "theta": 0.5, "psi0": 0.5},
    "horizon": 5.0,
}


def _pair() -> tuple[AgentCore, AgentCore]:
    from etswarm.topology.load import topology_from_document

    t = topology_from_document(TWO, "pair")
    return AgentCore(agent_config(t, 0)), AgentCore(agent_config(t, 1))


def _link(frm: Broadcast, to: AgentCore) -> None:
    assert to.receive(frm.t, frm.agent, frm.seq, frm.x_hat)


def test_two_cores_over_a_fake_link_reach_bipartite_consensus() -> None:
    """Two antagonistic agents, driven only by each other's broadcasts, end at x_a = -x_b."""
    a, b = _pair()
    ba, bb = a.start(np.array([0.9, -0.2])), b.start(np.array([0.1, 0.7]))
    _link(ba, b)
    _link(bb, a)
    a.begin()
    b.begin()
    fired = 0
    while True:
        t_a, t_b = a.next_event_time, b.next_event_time
        if min(t_a, t_b) == math.inf:
            break
        sender, other = (a, b) if t_a <= t_b else (b, a)
        _link(sender.fire(min(t_a, t_b)), other)
        fired += 1
    ra, rb = a.finish(5.0), b.finish(5.0)
    assert fired > 4
    np.testing.assert_allclose(ra.final_state, [-v for v in rb.final_state], atol=1e-2)
    assert ra.broadcasts == len(ra.trigger_times) == a.seq


def test_every_agent_broadcasts_at_time_zero() -> None:
    """start() is the paper's t_1 = 0 broadcast of x(0), seq 1."""
    a, _ = _pair()
    out = a.start(np.array([0.3, 0.4]))
    assert (out.t, out.seq, out.x_hat) == (0.0, 1, (0.3, 0.4))


def test_integers_given_as_a_state_are_held_and_sent_as_floats() -> None:
    """x(0) or a copy given as integers (a tuple of ints, say) is held and broadcast as floats:
    what goes on the wire is the same whatever number type the caller used."""
    a, b = _pair()
    out = a.start((1, 0))
    assert out.x_hat == (1.0, 0.0) and all(type(v) is float for v in out.x_hat)
    b.start((0.0, 1.0))
    assert b.receive(0.0, "a", 1, (2, 3))
    b.begin()
    fired = b.fire(0.1)
    assert all(type(v) is float for v in fired.x_hat) and all(type(v) is float for v in b.x)


def test_no_motion_and_no_plan_before_begin() -> None:
    """Until begin() the agent holds still (rule 1)."""
    a, b = _pair()
    a.start(np.array([0.3, 0.4]))
    _link(b.start(np.array([0.0, 0.0])), a)
    assert a.ready and a.next_event_time == math.inf


@pytest.mark.parametrize(
    ("sender", "seq", "x_hat"),
    [
        ("stranger", 2, [0.0, 0.0]),
        ("b", 1, [0.0, 0.0]),  # not above the seq already seen
        ("b", 0, [0.0, 0.0]),
        ("b", 5, [0.0, 0.0, 0.0]),
        ("b", 5, [float("nan"), 0.0]),
        ("b", 5, [float("inf"), 0.0]),
    ],
)
def test_bad_messages_are_rejected_and_counted(sender: str, seq: int, x_hat: list[float]) -> None:
    """A message from a non-neighbour, with an old seq, wrong dimension or non-finite is refused."""
    a, b = _pair()
    a.start(np.array([0.3, 0.4]))
    _link(b.start(np.array([0.0, 0.0])), a)
    a.begin()
    before = (a.next_event_time, a.x, a.received)
    assert not a.receive(0.1, sender, seq, np.array(x_hat))
    assert a.rejected == 1
    assert (a.next_event_time, a.received) == (before[0], before[2])
    assert a.x == before[1]


def test_time_never_goes_back() -> None:
    """Driving the core backwards in time is a shell bug and raises ProtocolViolation."""
    a, b = _pair()
    a.start(np.array([0.3, 0.4]))
    _link(b.start(np.array([0.0, 0.0])), a)
    a.begin()
    a.fire(0.5)
    with pytest.raises(ProtocolViolation):
        a.fire(0.25)


def test_after_a_broadcast_the_trigger_is_negative() -> None:
    """Right after its own broadcast an agent never plans to fire again at the same instant."""
    t = load_topology("paper-g1")
    core = AgentCore(agent_config(t, 1))
    core.start(np.array([0.5, -0.5, 0.2]))
    for j in t.neighbours(1):
        core.receive(0.0, t.agents[j[0]], 1, np.array([-0.3, 0.1, 0.9]))
    core.begin()
    t0 = core.next_event_time
    core.fire(t0)
    assert core.next_event_time > t0


def test_missing_neighbour_is_left_out_until_it_arrives() -> None:
    """Under faults an agent may begin without a neighbour; its input ignores that edge."""
    a, b = _pair()
    a.start(np.array([0.3, 0.4]))
    a.begin()
    assert a.u_hat == (0.0, 0.0)
    _link(b.start(np.array([0.0, 0.0])), a)
    assert any(v != 0.0 for v in a.u_hat)


def test_config_round_trips_exactly() -> None:
    """to_dict/from_dict (the wire form of the config) preserves every float bit for bit."""
    t = load_topology("paper-g1-leader")
    for i in range(t.n):
        cfg = agent_config(t, i)
        back = AgentConfig.from_dict(cfg.to_dict())
        assert back.gain == cfg.gain and back.protocol == cfg.protocol
        np.testing.assert_array_equal(back.weights, cfg.weights)
        np.testing.assert_array_equal(back.input_values, cfg.input_values)


def test_broadcasts_compare_by_value() -> None:
    """Two broadcasts are equal (and hash equal) exactly when agent, seq, t and x_hat are."""
    from etswarm.agents.core import Broadcast

    b = Broadcast("1", 2, 0.5, (1.0, 2.0))
    assert b == Broadcast("1", 2, 0.5, (1.0, 2.0)) and hash(b) == hash(Broadcast("1", 2, 0.5, (1.0, 2.0)))
    for other in (Broadcast("2", 2, 0.5, (1.0, 2.0)), Broadcast("1", 3, 0.5, (1.0, 2.0)),
                  Broadcast("1", 2, 0.25, (1.0, 2.0)), Broadcast("1", 2, 0.5, (1.0, 3.0))):  # fmt: skip
        assert b != other
    assert b != ("1", 2, 0.5, (1.0, 2.0))
    assert repr(b) == "Broadcast(agent='1', seq=2, t=0.5, x_hat=(1.0, 2.0))"


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-50-1"])
def test_agent_configs_are_each_agents_own(name: str) -> None:
    """agent_configs (every weight converted once) gives each agent exactly its agent_config."""
    from etswarm.agents.config import agent_configs

    t = load_topology(name)
    assert agent_configs(t, 1.5) == [agent_config(t, i, 1.5) for i in range(t.n)]
