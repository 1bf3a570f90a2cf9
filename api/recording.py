"""A recording read back as arrays (:class:`Recording`): what ``etswarm inspect`` and ``etswarm
report`` read, for any recording the project wrote."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from etswarm.agents.core import TracePoint
from etswarm.api.run import event_dtype, states_at
from etswarm.recorder.records import RunDocument, Verdict
from etswarm.topology.model import FloatArray, Topology


@dataclass(frozen=True)
class Recording:
    """An MCAP recording of a run (``DIR/recording.mcap``, ``etswarm record --out``), as arrays.

    Attributes
    ----------
    path : Path
        The file.
    run : dict
        The run's description (the ``etswarm.run`` metadata: run id, clock, topology, x0, t_end,
        faults, ...).
    verification : dict or None
        The recorder's verification as recorded (``ok``, ``recorded_broadcasts``,
        ``sent_broadcasts``, per agent, ``disagreement``); None in a file cut short before it.
    topology : Topology
        The recorded network.
    broadcasts : ndarray, shape (k,)
        The counted broadcasts in file order: a structured array of ``agent``, ``seq``, ``t``.
    x_hat : ndarray, shape (k, d)
        The broadcast states, row for row with ``broadcasts``.
    traces : tuple of n lists of (t, x, u_hat)
        Each agent's state and input at every input change, replayed from the broadcasts through
        the law (the floats of the recording's x(t) channels, and of ``simulate``'s traces).
    finished_at : ndarray, shape (n,)
        Where each agent's flow ends: the horizon, or its crash.
    truncated : bool
        The file ends without its footer (the recorder was stopped).
    """

    path: Path
    run: RunDocument
    verification: Verdict | None
    topology: Topology
    broadcasts: NDArray[np.void]
    x_hat: FloatArray
    traces: tuple[list[TracePoint], ...]
    finished_at: FloatArray
    truncated: bool

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> Recording:
        """Read and replay a recording.

        Raises
        ------
        RecordingError
            Not an etswarm recording, or one over a reading limit (one line).
        ValueError
            Broadcasts no run of the law can give (the replay disagrees with the file).
        """
        from etswarm.recorder.mcap_io import read_recording
        from etswarm.recorder.replay import replay_recording

        file = Path(path)
        rec = read_recording(file)
        topology, _, rep = replay_recording(rec, str(file))
        agents = topology.agents
        rows = [(a, int(m["seq"]), float(m["t"])) for a, m in rec.states]
        broadcasts = np.array(rows, dtype=event_dtype(agents))
        x_hat = np.array([m["x_hat"] for _, m in rec.states], dtype=np.float64).reshape(len(rows), -1)
        ends = np.array([r.finished_at for r in rep.reports], dtype=np.float64)
        traces = tuple(rep.traces)
        run, verification, cut = rec.run, rec.verification, rec.truncated
        return cls(file, run, verification, topology, broadcasts, x_hat, traces, ends, cut)

    @property
    def t_end(self) -> float:
        """The run's horizon."""
        return float(self.run["t_end"])

    @property
    def counts(self) -> dict[str, int]:
        """Recorded broadcasts per agent, in agent order."""
        agents, k = np.unique(self.broadcasts["agent"], return_counts=True)
        got = dict(zip(agents.tolist(), k.tolist(), strict=True))
        return {a: int(got.get(a, 0)) for a in self.topology.agents}

    def x_records(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Each agent's x(t) records, as the recording's ``/agent/<id>/x`` channels hold them: the
        times (m,) of its input changes and its end, and x there (m, d)."""
        out = {}
        for i, (agent, trace) in enumerate(zip(self.topology.agents, self.traces, strict=True)):
            times = np.array([p[0] for p in trace] + [self.finished_at[i]], dtype=np.float64)
            out[agent] = (times, states_at(self.topology, self.traces, self.finished_at, times)[:, i, :])
        return out

    def states(self, ts: ArrayLike) -> FloatArray:
        """Every agent's state at the sim times ``ts``, exactly (:meth:`etswarm.Run.states`): shape
        (k, n, d)."""
        return states_at(self.topology, self.traces, self.finished_at, ts)
