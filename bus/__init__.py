"""Key expressions, wire messages, zenoh session configuration and fault injection."""

from bus.native import extend

extend(__path__, "bus")  # the compiled wire codec, keys and plans, when current (bus/native.py)
