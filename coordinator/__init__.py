"""Loads a topology, configures agents, runs the clocks, launches swarms; the CLI."""

from agents.native import extend

extend(__path__, "coordinator")  # the compiled sequencer and simulate (agents/native.py)
