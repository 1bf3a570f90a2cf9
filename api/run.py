"""A run's results as data (:class:`Run`), and the two ways to make one from Python: the whole
swarm in this process on the exact clock (:func:`simulate`), or the networked swarm of OS
processes over zenoh (:func:`run`)."""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from etswarm.agents.core import TracePoint
from etswarm.bus.clock import ClockKind
from etswarm.bus.data import JSONValue
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.sequencer import MAX_EVENTS, EventBudgetExceeded
from etswarm.coordinator.summary import Summary, Verification
from etswarm.faults.plan import FaultPlan
from etswarm.topology.errors import TopologyError
from etswarm.topology.model import FloatArray, Topology

if TYPE_CHECKING:
    import pandas
    from matplotlib.figure import Figure

# What `faults=` takes: a plan, its document (the YAML file's content as a mapping), or a file.
Faults = FaultPlan | Mapping[str, JSONValue] | str | os.PathLike[str] | None


def event_dtype(agents: Sequence[str]) -> np.dtype[np.void]:
    """The dtype of :attr:`Run.events`: ``agent`` (the id), ``seq`` (from 1) and ``t``."""
    width = max((len(a) for a in agents), default=1)
    return np.dtype([("agent", f"U{width}"), ("seq", np.int64), ("t", np.float64)])


def events_of(agents: Sequence[str], trigger_times: Mapping[str, Sequence[float]]) -> NDArray[np.void]:
    """Every broadcast as (agent, seq, t), ordered by t, then by the agents' file order."""
    rows = [(t, k, a, seq) for k, a in enumerate(agents) for seq, t in enumerate(trigger_times[a], 1)]
    rows.sort(key=lambda r: (r[0], r[1], r[3]))
    return np.array([(a, seq, t) for t, _, a, seq in rows], dtype=event_dtype(agents))


def states_at(
    topology: Topology, traces: Sequence[list[TracePoint]], finished_at: FloatArray, ts: ArrayLike
) -> FloatArray:
    """Each agent's state at ``ts`` from its trace: x at an input change, the closed form
    ``x_k + sat(u_hat_k) (t - t_k)`` between two, frozen from ``finished_at`` on. Shape (k, n, d)."""
    t = np.atleast_1d(np.asarray(ts, dtype=np.float64))
    d = topology.dimension
    level = float(topology.protocol.saturation)
    out = np.empty((t.size, topology.n, d))
    for i, trace in enumerate(traces):
        times = np.array([p[0] for p in trace], dtype=np.float64)
        x = np.array([p[1] for p in trace], dtype=np.float64).reshape(len(trace), d)
        u = np.array([p[2] for p in trace], dtype=np.float64).reshape(len(trace), d)
        s = np.clip(u, -level, level)
        at = np.clip(t, times[0], finished_at[i])
        k = np.searchsorted(times, at, side="right") - 1
        tau = (at - times[k])[:, None]
        out[:, i, :] = np.where(tau > 0.0, x[k] + s[k] * tau, x[k])
    return out


@dataclass(frozen=True)
class Run:
    """One run's results, on any clock.

    Attributes
    ----------
    topology : Topology
        The network the run was on (with the run's horizon).
    clock : str
        ``"exact"`` (:func:`simulate`), ``"virtual"`` or ``"realtime"`` (:func:`run`).
    t_end : float
        The horizon, in sim seconds.
    x0 : ndarray, shape (n, d)
        The initial states, rows in agent order.
    summary : Summary
        The run summary (docs/design.md, Run summary): what ``summary.json`` holds.
    events : ndarray, shape (k,)
        Every broadcast, a structured array of ``agent`` (str), ``seq`` (int, from 1) and ``t``
        (float), ordered by t and then by agent order.
    traces : tuple of n lists of (t, x, u_hat)
        Each agent's state and input at every input change: x(t) between two changes is the
        closed form ``x + sat(u_hat) (t - t_k)`` (docs/design.md, The mathematics).
    finished_at : ndarray, shape (n,)
        Where each agent's flow ends: the horizon, or its crash time.
    recording : Path or None
        The MCAP recording of a networked run (None for :func:`simulate`).
    """

    topology: Topology
    clock: str
    t_end: float
    x0: FloatArray
    summary: Summary
    events: NDArray[np.void]
    traces: tuple[list[TracePoint], ...]
    finished_at: FloatArray
    recording: Path | None = None

    @property
    def counts(self) -> dict[str, int]:
        """Broadcasts per agent (the initial one and any keepalives included), in agent order."""
        return dict(self.summary["broadcasts"])

    @property
    def total_broadcasts(self) -> int:
        """All broadcasts of the run."""
        return self.summary["total_broadcasts"]

    @property
    def t_sf(self) -> float:
        """T_sf: the end of the last interval in which any input was saturated (0: never)."""
        return self.summary["t_sf"]

    @property
    def verification(self) -> Verification | None:
        """The recorder's verification of the counts (a networked run; None for :func:`simulate`)."""
        return self.summary.get("verification")

    def states(self, ts: ArrayLike) -> FloatArray:
        """Every agent's state at the sim times ``ts``, exactly: the value of the trace at an
        input change and the closed form between two (each agent's flow ends at its crash).

        Parameters
        ----------
        ts : array_like, shape (k,)
            Sim times, in seconds (clipped to [0, the agent's end]).

        Returns
        -------
        ndarray, shape (k, n, d)
        """
        return states_at(self.topology, self.traces, self.finished_at, ts)

    def consensus_error(self, ts: ArrayLike) -> FloatArray:
        """The consensus error at the sim times ``ts`` (shape (k,)) over the agents alive then
        (a crashed agent from its crash on is not): leaderless ``max_i ||sigma_i x_i - mean_j
        sigma_j x_j||``, leader-follower ``max_i ||sigma_i x_i - w0||`` (NaN: nobody alive)."""
        t = np.atleast_1d(np.asarray(ts, dtype=np.float64))
        gauged = self.topology.sigma[None, :, None] * self.states(t)
        crashed = self.summary["crashed"]
        crash = np.array([crashed.get(a, np.inf) for a in self.topology.agents], dtype=np.float64)
        target = self.topology.consensus_target()
        out = np.full(t.size, np.nan)
        for k in range(t.size):
            rows = gauged[k][crash > t[k]]
            if len(rows):
                ref = rows.mean(axis=0) if target is None else target
                out[k] = float(np.max(np.linalg.norm(rows - ref, axis=1)))
        return out

    def to_pandas(self) -> pandas.DataFrame:
        """The events as a pandas DataFrame (columns ``agent``, ``seq``, ``t``); pandas is an
        optional extra: ``pip install 'etswarm[pandas]'``."""
        try:
            import pandas
        except ImportError:
            raise ImportError("Run.to_pandas needs pandas: pip install 'etswarm[pandas]'") from None
        return pandas.DataFrame({name: self.events[name] for name in ("agent", "seq", "t")})

    def plot(self) -> list[Figure]:
        """The run's figures as matplotlib figures: trajectories, inputs, triggers (the paper's
        Figures 2 to 4 up to ten agents; the swarm's views beyond)."""
        from etswarm.figures.data import figure_data
        from etswarm.figures.plots import figures

        s = self.summary
        data = figure_data(
            self.topology, list(self.traces), s["trigger_times"], self.t_end, s["t_sf"],
            crashes=dict(s["crashed"]),
        )  # fmt: skip
        return figures(data)


InitialStates = ArrayLike | Mapping[str, Sequence[float]] | None


def initial(topology: Topology, x0: InitialStates, seed: int | None) -> FloatArray:
    """x0 of shape (n, d): given (an array, or {agent: [d floats]}), or from ``seed`` (default 0)."""
    from etswarm.topology.initial import initial_states
    from etswarm.topology.limits import magnitude_ok

    if x0 is not None and seed is not None:
        raise TopologyError("x0 and x0_seed: give one of them")
    if x0 is None:
        return initial_states(topology, 0 if seed is None else seed)
    n, d = topology.n, topology.dimension
    if isinstance(x0, Mapping):
        unknown = [a for a in x0 if a not in topology.agents]
        if unknown:
            raise TopologyError(f"x0: unknown agent '{unknown[0]}'")
        missing = [a for a in topology.agents if a not in x0]
        if missing:
            raise TopologyError(f"x0: no initial state for agent '{missing[0]}'")
        x0 = [list(x0[a]) for a in topology.agents]
    try:
        out = np.array(x0, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TopologyError(f"x0: not an array of numbers ({exc})") from None
    if out.shape != (n, d):
        raise TopologyError(f"x0: expected shape ({n}, {d}) (agents, dimension), got {out.shape}")
    if not all(magnitude_ok(float(v)) for v in out.ravel()):
        raise TopologyError("x0: every entry must be finite, of magnitude at most 1e40")
    return out


def with_horizon(topology: Topology, t_end: float | None) -> Topology:
    """``topology`` with the run's horizon (None: its own), checked as ``--t-end`` is."""
    if t_end is None or t_end == topology.horizon:
        return topology
    from etswarm.topology.load import topology_from_document

    if not topology.document:
        raise TopologyError(f"{topology.name}: t_end: this topology has no document to give a horizon")
    from etswarm.api.topology import Topology as Public

    label = topology.source or topology.name
    return Public.of(topology_from_document(topology.document, label, {"horizon": t_end}))


def fault_plan(
    topology: Topology, faults: Faults, clock: ClockKind, t_end: float, *, drop: float | None = None,
    delay: float | None = None, fault_seed: int | None = None,
) -> FaultPlan | None:  # fmt: skip
    """The run's fault plan (None: it does nothing), checked against the run as ``--faults`` is."""
    from etswarm.faults.parse import build_plan, load_fault_document

    if isinstance(faults, FaultPlan):
        if drop is not None or delay is not None or fault_seed is not None:
            raise TypeError("drop, delay and fault_seed go with a plan document or file, not a FaultPlan")
        doc: dict[str, JSONValue] | None = cast("dict[str, JSONValue]", faults.to_dict())
        label = "faults"
    elif isinstance(faults, str | os.PathLike):
        doc, label = load_fault_document(Path(faults)), str(faults)
    else:
        doc, label = (None if faults is None else cast("dict[str, JSONValue]", dict(faults))), "faults"
    plan = build_plan(doc, drop=drop, delay=delay, seed=fault_seed, agents=topology.agents,
                      horizon=t_end, clock=clock, label=label)  # fmt: skip
    return plan if plan.active else None


def simulate(
    topology: Topology, *, t_end: float | None = None, x0: InitialStates = None,
    x0_seed: int | None = None, faults: Faults = None, drop: float | None = None, delay: float | None = None,
    fault_seed: int | None = None, max_silence: float | None = None, max_events: int = MAX_EVENTS,
) -> Run:  # fmt: skip
    """The whole swarm in this process, on the exact clock (``etswarm simulate``).

    Parameters
    ----------
    topology : Topology
        The network (:meth:`Topology.load`, :meth:`Topology.from_arrays`).
    t_end : float, optional
        The horizon in sim seconds (default: the topology's).
    x0 : array_like, shape (n, d), or mapping {agent: [d floats]}, optional
        The initial states; else ``x0_seed``.
    x0_seed : int, optional
        ``x0 = numpy.random.default_rng(x0_seed).uniform(-1, 1, (n, d))`` (default seed 0).
    faults : FaultPlan, mapping or path, optional
        A fault plan (docs/design.md, Faults): a plan, its document, or a YAML file.
    drop, delay, fault_seed : optional
        ``--drop``, ``--delay`` and ``--fault-seed``: one rule for every link, after the plan's.
    max_silence : float, optional
        Keepalive: every agent broadcasts at least every ``max_silence`` sim seconds.
    max_events : int
        The event budget.

    Raises
    ------
    TopologyError, FaultPlanError, EventBudgetExceeded
        Bad input (one line, the message ``etswarm simulate`` prints).
    """
    from etswarm.coordinator.request import simulate_request
    from etswarm.coordinator.summary import build_summary

    topology = with_horizon(topology, t_end)
    horizon = topology.horizon
    start = initial(topology, x0, x0_seed)
    exact = ClockKind.EXACT
    plan = fault_plan(topology, faults, exact, horizon, drop=drop, delay=delay, fault_seed=fault_seed)
    request = RunRequest("", topology, start, horizon, plan, max_silence, clock=ClockKind.EXACT,
                         max_events=max_events)  # fmt: skip
    try:
        result = simulate_request(request, trace=True)
    except EventBudgetExceeded as exc:
        raise EventBudgetExceeded(f"{topology.name}: {exc}") from None
    summary = build_summary(topology, ClockKind.EXACT, result.t_end, result.reports, links=result.links)
    ends = np.array([r.finished_at for r in result.reports], dtype=np.float64)
    return Run(topology, ClockKind.EXACT, result.t_end, start, summary,
               events_of(topology.agents, summary["trigger_times"]), tuple(result.traces), ends)  # fmt: skip


def run(
    topology: Topology, *, clock: str = "virtual", speed: float = 1.0, t_end: float | None = None,
    x0: InitialStates = None, x0_seed: int | None = None,
    faults: Faults = None, drop: float | None = None, delay: float | None = None,
    fault_seed: int | None = None, max_silence: float | None = None, max_events: int = MAX_EVENTS,
    out: str | os.PathLike[str] | None = None, run_id: str | None = None, progress: bool = False,
) -> Run:  # fmt: skip
    """The networked swarm (``etswarm run``): an embedded zenoh router, the recorder and one OS
    process per agent, on the virtual clock (bit-identical to :func:`simulate`) or the real-time
    clock. Every process it started has ended when it returns or raises.

    Parameters
    ----------
    clock : {"virtual", "realtime"}
        The coordinator grants every event, or every agent runs on wall time.
    speed : float
        ``realtime``: sim time = speed x wall time.
    out : path, optional
        Where the recording, summary.json and the logs go (default: a new temporary folder).
    run_id : str, optional
        The run id (default: random).
    progress : bool
        Show the run's progress on stderr (off by default).
    t_end, x0, x0_seed, faults, drop, delay, fault_seed, max_silence, max_events
        As for :func:`simulate`.

    Raises
    ------
    TopologyError, FaultPlanError, ValueError
        Bad input, before any process starts.
    RunFailed
        The run broke off (an agent killed, the recorder gone, ...): one line naming the cause.
    """
    from etswarm.coordinator.launch import RunOptions, run_swarm
    from etswarm.recorder.mcap_io import read_recording
    from etswarm.recorder.replay import replay_recording
    from etswarm.security.ids import check_run_id

    kind = ClockKind(clock)
    if kind == ClockKind.EXACT:
        raise ValueError("clock: 'exact' is etswarm.simulate; run takes 'virtual' or 'realtime'")
    ident = check_run_id(run_id) if run_id is not None else uuid.uuid4().hex[:8]
    topology = with_horizon(topology, t_end)
    horizon = topology.horizon
    start = initial(topology, x0, x0_seed)
    plan = fault_plan(topology, faults, kind, horizon, drop=drop, delay=delay, fault_seed=fault_seed)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix=f"etswarm-{ident}-"))
    request = RunRequest(ident, topology, start, horizon, plan, max_silence, clock=kind, speed=speed,
                         max_events=max_events, document=topology.document)  # fmt: skip
    shown = _progress_lines(horizon) if progress else None
    summary = run_swarm(request, RunOptions(out=folder, progress=shown))
    written = folder / ".summary.json.tmp"  # then renamed: never a summary half-written
    written.write_text(json.dumps(summary, indent=2) + "\n")
    written.replace(folder / "summary.json")
    recording = folder / "recording.mcap"
    _, _, rep = replay_recording(read_recording(recording), str(recording))
    ends = np.array([r.finished_at for r in rep.reports], dtype=np.float64)
    return Run(topology, kind, horizon, start, summary, events_of(topology.agents, summary["trigger_times"]),
               tuple(rep.traces), ends, recording)  # fmt: skip



def _progress_lines(t_end: float, every: float = 2.0) -> Callable[[float, int], None]:
    """The run's progress as a plain line on stderr at most every ``every`` seconds."""
    last = [-math.inf]

    def show(t: float, broadcasts: int) -> None:
        now = time.monotonic()
        if now - last[0] >= every:
            last[0] = now
            counted = "" if broadcasts < 0 else f", {broadcasts} broadcasts"
            print(f"etswarm: sim time t = {t:.3g} / {t_end:g} s{counted}", file=sys.stderr, flush=True)

    return show
