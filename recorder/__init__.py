"""Subscribes to a run, writes the recording, verifies counts, inspects, plots."""

from etswarm.bus.native import extend

extend(__path__, __name__)  # the compiled recorder node, timeline and live view (bus/native.py)
