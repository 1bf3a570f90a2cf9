"""Fault injection (docs/design.md): plans, their reading, and the receiver-side inbox."""

from etswarm.bus.native import extend

extend(__path__, __name__)  # the compiled inbox, when built from these sources (bus/native.py)
