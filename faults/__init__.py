"""Fault injection (docs/design.md): plans, their reading, and the receiver-side inbox."""

from bus.native import extend

extend(__path__, "faults")  # the compiled inbox, when built from these sources (bus/native.py)
