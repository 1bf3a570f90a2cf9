"""Which law an agent runs: :func:`make_law` builds it from the agent's configuration."""

from __future__ import annotations

from etswarm.agents.config import AgentConfig
from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.laws.dynamic import DynamicLaw
from etswarm.agents.laws.periodic import PeriodicLaw
from etswarm.agents.laws.petc import PetcLaw
from etswarm.agents.laws.static import StaticLaw
from etswarm.agents.laws.threshold import ThresholdLaw


def make_law(config: AgentConfig) -> TriggerLaw:
    """The law of agent ``config.agent`` (``config.law``, checked when it was made), fresh: a law
    is never shared between agents."""
    spec = config.law
    kind = spec.kind
    if kind == "dynamic":
        return DynamicLaw(config.protocol, config.gain)
    if kind == "static":
        return StaticLaw(config.gain)
    if kind == "threshold":
        return ThresholdLaw(spec.value("c0"), spec.value("c1"), spec.value("alpha"))
    if kind == "periodic":
        return PeriodicLaw(spec.value("h"))
    if kind == "petc":
        return PetcLaw(spec.value("h"), config.gain)
    raise ValueError(f"unknown law {kind!r}")  # not reached: a LawSpec is checked when made
