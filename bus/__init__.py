"""Key expressions, wire messages, zenoh session configuration and fault injection."""

from etswarm.bus.native import extend

extend(__path__, __name__)  # the compiled wire codec, keys and plans, when current (bus/native.py)
