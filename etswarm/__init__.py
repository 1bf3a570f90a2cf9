"""etswarm: dynamic event-triggered bipartite consensus on matrix-weighted networks, as a real swarm.

The one import package of the project. Its parts live in the repository's top-level folders and
are installed under this name: :mod:`etswarm.topology`, :mod:`etswarm.bus`, :mod:`etswarm.faults`,
:mod:`etswarm.security`, :mod:`etswarm.agents`, :mod:`etswarm.figures`, :mod:`etswarm.recorder`,
:mod:`etswarm.coordinator` and the command line, :mod:`etswarm.cli`.

Importing ``etswarm`` imports nothing else: an agent process (``python -m
etswarm.agents.process``) starts a thousand times on one machine and pays only for what it uses.
"""
