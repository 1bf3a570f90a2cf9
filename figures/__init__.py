"""The figures of a run: the numbers behind them as data objects (:mod:`etswarm.figures.data`), and
matplotlib figures drawn from those alone (:mod:`etswarm.figures.plots`: the paper's views up to ten
agents, :mod:`etswarm.figures.paper`; the large swarm's, :mod:`etswarm.figures.swarm`; what they
share, :mod:`etswarm.figures.common`). ``simulate`` draws them with no recording, ``report`` from
one: the figures belong to neither the exact clock nor the recorder.
"""
