"""Which law an agent runs: :func:`make_law` builds it from the agent's configuration."""

from __future__ import annotations

from etswarm.agents.config import AgentConfig
from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.laws.dynamic import DynamicLaw


def make_law(config: AgentConfig) -> TriggerLaw:
    """The law of agent ``config.agent``, fresh (a law is never shared between agents)."""
    return DynamicLaw(config.protocol, config.gain)
