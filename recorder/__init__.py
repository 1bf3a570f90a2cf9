"""Subscribes to a run, writes the recording, verifies counts, inspects, plots."""

from bus.native import extend

extend(__path__, "recorder")  # the compiled recorder node, timeline and live view (bus/native.py)
