"""The run: the exact clock, the sequencer the virtual clock shares with it, the lifecycle and its
clock drivers, the launcher of a swarm of processes, the run summary and ``etswarm agents``."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "guard",
    "virtual",
    "sequencer",
    "batches",
    "simulate",
)
extend(__path__, __name__)  # the compiled sequencer and simulate, when built from these sources
