"""Loads a topology, configures agents, runs the clocks, launches swarms; the CLI."""

from etswarm.bus.native import extend

extend(__path__, __name__)  # the compiled sequencer and simulate (bus/native.py)
