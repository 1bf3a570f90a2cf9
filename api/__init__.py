"""The public Python API's implementation (re-exported by :mod:`etswarm`): a run's results as data
(:mod:`etswarm.api.run`) and a recording read back (:mod:`etswarm.api.recording`)."""
