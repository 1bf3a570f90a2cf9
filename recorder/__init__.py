"""Subscribes to a run, writes the recording, verifies counts, inspects, plots."""
