"""The trigger-law seam (etswarm.agents.laws.base): the paper's law behind it runs today's runs bit
for bit, and every law's lower bound on its next firing is a lower bound."""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore
from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.laws.dynamic import DynamicLaw
from etswarm.coordinator.simulate import simulate
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states

ROOT = Path(__file__).resolve().parents[1]

# sha256 (first 16 hex digits) of repr([(trigger_times, final_state, psi) per agent]) of a run from
# x0 seed 0, as bench/perf.py hashes them, taken on 392ac4a (before the seam), compiled and pure alike.
PINNED = {
    ("paper-g1", None): (479, "862b85272f994bec"),
    ("paper-g1-leader", None): (614, "8f3173debd670cf5"),
    ("random-1000-1", 0.3): (3907, "3509643e41efb58f"),
    ("random-1000", None): (23611, "bc646f972778ea98"),
}
HASH = """
import hashlib, sys
from etswarm.coordinator.simulate import simulate
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
name, horizon = sys.argv[1], (None if sys.argv[2] == "-" else float(sys.argv[2]))
t = load_topology(name, None if horizon is None else {"horizon": horizon})
r = simulate(t, initial_states(t, 0))
floats = [(rep.trigger_times, rep.final_state, rep.psi) for rep in r.reports]
print(len(r.broadcasts), hashlib.sha256(repr(floats).encode()).hexdigest()[:16])
"""


def _hash(name: str, horizon: float | None) -> tuple[int, str]:
    t = load_topology(name, None if horizon is None else {"horizon": horizon})
    r = simulate(t, initial_states(t, 0))
    floats = [(rep.trigger_times, rep.final_state, rep.psi) for rep in r.reports]
    return len(r.broadcasts), hashlib.sha256(repr(floats).encode()).hexdigest()[:16]


@pytest.mark.pure
@pytest.mark.parametrize(("name", "horizon"), [k for k in PINNED if k[0] != "random-1000"])
def test_the_dynamic_law_runs_todays_runs_bit_for_bit(name: str, horizon: float | None) -> None:
    """paper-g1, paper-g1-leader and random-1000-1 (to t = 0.3): every trigger time, final state and
    psi hash as before the seam (392ac4a), in this process's kernel (compiled when built)."""
    assert _hash(name, horizon) == PINNED[(name, horizon)]


@pytest.mark.slow
@pytest.mark.pure
def test_random_1000_to_its_horizon_is_bit_for_bit_too() -> None:
    """random-1000 to its horizon (23,611 broadcasts): the same hash as before the seam."""
    assert _hash("random-1000", None) == PINNED[("random-1000", None)]


@pytest.mark.processes
@pytest.mark.parametrize(("name", "horizon"), [k for k in PINNED if k[0] != "random-1000"])
def test_the_pure_python_law_runs_them_bit_for_bit(name: str, horizon: float | None) -> None:
    """The same hashes from the sources as Python (ETSWARM_PURE=1), whatever this process runs."""
    env = {**os.environ, "ETSWARM_PURE": "1"}
    args = [name, "-" if horizon is None else repr(horizon)]
    out = subprocess.run([sys.executable, "-c", HASH, *args], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120, check=True)  # fmt: skip
    count, digest = out.stdout.split()
    assert (int(count), digest) == PINNED[(name, horizon)]


def _started(max_silence: float | None = None) -> AgentCore:
    t = load_topology("paper-g1")
    core = AgentCore(agent_config(t, 0), max_silence=max_silence)
    core.start([0.5, -0.5, 0.2])
    for j in core.config.neighbours:
        core.receive(0.0, j, 1, [-0.5, 0.5, -0.2])
    core.begin()
    return core


@pytest.mark.pure
def test_the_earliest_firing_is_between_now_and_the_plan() -> None:
    """Every law says the current time unless it proves a later bound (seam rule 5): the dynamic
    law's bound (its lookahead, etswarm.agents.lookahead) lies between the core's t_ref and its
    plan, and the base class's is the time asked about."""
    core = _started()
    assert isinstance(core.law, DynamicLaw)
    assert 0.0 < core.earliest_fire() <= core.next_event_time  # saturated: a real lookahead
    t1 = 0.5 * core.next_event_time
    core.receive(t1, "2", 2, [-0.4, 0.4, -0.1])
    assert t1 <= core.earliest_fire() <= core.next_event_time
    assert TriggerLaw().earliest_fire(2.5) == 2.5
    core.finish(1.0)
    assert core.earliest_fire() == math.inf  # a finished agent fires no more


@pytest.mark.pure
@pytest.mark.source_only
def test_a_keepalive_due_before_the_laws_bound_is_the_bound() -> None:
    """With --max-silence the keepalive is a firing too: the bound is never after it (a law with
    lookahead subclassed in Python, so on the sources only)."""

    class Later(DynamicLaw):
        def earliest_fire(self, t: float, reach: object = None) -> float:  # lookahead far ahead
            return t + 100.0

    core = _started(max_silence=0.25)
    law = Later(core.config.protocol, core.config.gain)
    law.psi, law.interval, law.t_ref = core.law.internal() or 0.0, core.law.interval, 0.0  # type: ignore[attr-defined]
    core.law = law
    assert core.earliest_fire() == 0.25  # the keepalive, 0.25 after the broadcast at 0


@pytest.mark.pure
def test_the_base_law_has_no_internal_variable_and_needs_every_interval() -> None:
    """A law must implement its interval and crossing; the base has no psi and is never due."""
    law = TriggerLaw()
    assert (law.internal(), law.restart_due()) == (None, False)
    law.advance(1.0), law.fired(1.0), law.restart()  # no internal variable: nothing to do
    with pytest.raises(NotImplementedError):
        law.start_interval(0.0, 1.0, 0.0, 0.0, 0.1)
    with pytest.raises(NotImplementedError):
        law.next_trigger(1.0)
