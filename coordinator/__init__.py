"""Loads a topology, configures agents, runs the clocks, launches swarms; the CLI."""

from bus.native import extend

extend(__path__, "coordinator")  # the compiled sequencer and simulate (bus/native.py)
