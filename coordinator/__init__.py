"""Loads a topology, configures agents, runs the clocks, launches swarms; the CLI."""
