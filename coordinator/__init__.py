"""Loads a topology, configures agents, runs the clocks, launches swarms; the CLI."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "guard",
    "virtual",
    "sequencer",
    "simulate",
)
extend(__path__, __name__)  # the compiled sequencer and simulate, when built from these sources
