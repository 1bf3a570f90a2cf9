"""Subscribes to a run, writes the recording, verifies counts, inspects, plots."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "node",
    "timeline",
    "live",
    "mcap_writer",
    "topics",
    "derived",
)
extend(__path__, __name__)  # the compiled node, timeline and live view, when built from these sources
