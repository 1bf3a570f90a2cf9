"""Key expressions, wire messages, zenoh session configuration and fault injection."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "clock",
    "delivery",
    "wire",
    "answers",
    "keys",
    "plan",
)
extend(__path__, __name__)  # the compiled wire codec, keys and plans, when built from these sources
