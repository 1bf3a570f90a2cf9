"""Fault injection (docs/design.md): plans, their reading, and the receiver-side inbox."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "inbox",
)
extend(__path__, __name__)  # the compiled inbox, when built from these sources
