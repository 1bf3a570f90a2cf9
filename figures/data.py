"""The numbers behind the figures, apart from any drawing (the python-control habit: numerics
return a data object, :mod:`etswarm.figures.plots` only draws it).

Each agent's state is piecewise linear and its hat input piecewise constant between the instants
its input changes, so the traces ``(t, x, u_hat)`` give ``x_i(t) = x_i(t_k) + sat_D(u_hat_i(t_k))
(t - t_k)`` (eq. 1, docs/design.md) exactly at any t. A crashed agent has no state after its
crash: it is NaN there, and the statistics over agents are over the agents alive at each t. Pure
(numpy only): no matplotlib here.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from etswarm.agents.core import TracePoint
from etswarm.faults.plan import FaultPlan
from etswarm.topology.model import FloatArray, Topology

Trace = Sequence[TracePoint]
IntArray = npt.NDArray[np.intp]

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)  # the bands: 5-95%, 25-75%, the median
PAPER_MAX_AGENTS = 10  # up to this many agents, the paper's figures (one curve per agent)
MAX_COMPONENTS = 6  # state components drawn (d can be up to 64); every statistic uses all d
GRID_POINTS = 600  # the uniform grid of the large-swarm figures (and added to the exact grid)
RATE_BINS = 100  # time bins of the trigger-rate heat map
RATE_ROWS = 100  # rows of the heat map at most (agents are grouped beyond)
INTERVAL_BINS = 40  # log-spaced bins of the inter-event time histogram

WindowKind = Literal["partition", "lossy", "pause"]


@dataclass(frozen=True)
class FaultWindow:
    """A time window of a fault plan, [start, end) in sim seconds, clipped to the run.

    ``kind``: ``partition`` (a windowed link rule that drops every copy), ``lossy`` (a windowed
    rule that drops some copies or delays them) or ``pause`` (an agent's process stopped).
    Overlapping windows of one kind are merged.
    """

    kind: WindowKind
    start: float
    end: float


def fault_windows(plan: FaultPlan | None, t_end: float) -> tuple[FaultWindow, ...]:
    """The windows of ``plan`` worth shading, merged per kind, in time order within each kind.

    A rule without a window acts over the whole run and is not a window; a windowed rule that
    neither drops nor delays (an exception to later rules) is no fault.
    """
    if plan is None:
        return ()
    spans: dict[WindowKind, list[tuple[float, float]]] = {"partition": [], "lossy": [], "pause": []}
    for rule in plan.links:
        if rule.window is None or (rule.drop <= 0.0 and rule.delay is None):
            continue
        spans["partition" if rule.drop >= 1.0 else "lossy"].append(rule.window)
    spans["pause"] = [(at, at + duration) for _, at, duration in plan.pauses]
    out = []
    for kind, found in spans.items():
        merged: list[list[float]] = []
        for a, b in sorted((max(a, 0.0), min(b, t_end)) for a, b in found):
            if b <= a:
                continue
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        out += [FaultWindow(kind, a, b) for a, b in merged]
    return tuple(out)


@dataclass(frozen=True)
class FigureData:
    """Everything the figures of one run show, as arrays (n agents, m grid times, c drawn
    components ``min(d, MAX_COMPONENTS)``, q = ``len(QUANTILES)``).

    Attributes
    ----------
    name, kind : the topology's name; ``"leaderless"`` or ``"leader-follower"``.
    agents : the agent ids in file order, (n,); ``sigma`` their gauge D* = diag(sigma_i I), (n,).
    dimension : d, the state dimension; ``saturation`` D of sat_D (eq. 1).
    t_end, t_sf : the horizon; T_sf, the last instant any input was saturated (0: never).
    grid : the times, (m,): every trace instant plus a uniform grid up to ``PAPER_MAX_AGENTS``
        agents (the curves are then exact), the uniform grid of ``GRID_POINTS`` beyond.
    states : x_i(t) on the grid, (n, m, c); NaN after the agent's crash.
    gauged_bands : the ``QUANTILES`` of sigma_i x_i over the agents alive at each t, (q, m, c).
    gauge_average : (1/|alive|) sum_i sigma_i x_i (the paper's Remark: invariant after T_sf), (m, c).
    disagreement : the consensus error at each t, (m,): ``max_i ||sigma_i x_i - mean_j sigma_j
        x_j||`` (leaderless) or ``max_i ||sigma_i x_i - sigma_l w_l||`` (leader-follower), over
        all d components and the agents alive at t (docs/design.md, Reported quantities).
    input_bands : the ``QUANTILES`` of sigma_i u_hat_i over the agents alive at t, (q, m, c).
    saturated_fraction : the share of the alive agents whose input is saturated (some
        component ``|u_hat| > D``, strict), (m,).
    inputs : per agent, ``(edges (k+1,), u_hat (k, c))``: the hat input as steps, to the crash
        or the horizon.
    trigger_times : per agent, its broadcast instants, (b_i,).
    rank : the agent indices, busiest (most broadcasts) first, (n,).
    per_row, rate_edges, rates : the trigger-rate heat map: rows of ``per_row`` agents in
        ``rank`` order, time bins ``rate_edges`` (RATE_BINS + 1,), broadcasts per agent per
        second ``rates`` (rows, RATE_BINS).
    interval_edges, interval_counts : the histogram of the inter-event times of every agent,
        on log-spaced edges (K + 1,) and (K,); empty when no agent broadcast twice.
    shortest : the shortest inter-event time (None: none).
    crashes : each agent's crash time, NaN for none, (n,); ``crash_states`` x_i there, (n, c).
    windows : the fault plan's windows (:func:`fault_windows`).
    named : the agents the large-swarm figures draw by name, as (index, why): the busiest, the
        quietest, the farthest from agreement at the horizon, and the first to crash.
    """

    name: str
    kind: str
    agents: tuple[str, ...]
    sigma: FloatArray
    dimension: int
    saturation: float
    t_end: float
    t_sf: float
    grid: FloatArray
    states: FloatArray
    gauged_bands: FloatArray
    gauge_average: FloatArray
    disagreement: FloatArray
    input_bands: FloatArray
    saturated_fraction: FloatArray
    inputs: tuple[tuple[FloatArray, FloatArray], ...]
    trigger_times: tuple[FloatArray, ...]
    rank: IntArray
    per_row: int
    rate_edges: FloatArray
    rates: FloatArray
    interval_edges: FloatArray
    interval_counts: FloatArray
    shortest: float | None
    crashes: FloatArray
    crash_states: FloatArray
    windows: tuple[FaultWindow, ...]
    named: tuple[tuple[int, str], ...]

    @property
    def n(self) -> int:
        """The number of agents."""
        return len(self.agents)

    @property
    def components(self) -> int:
        """c, the number of state components drawn."""
        return int(self.states.shape[2])

    @property
    def paper_view(self) -> bool:
        """Whether the figures are the paper's (one curve per agent): up to PAPER_MAX_AGENTS."""
        return self.n <= PAPER_MAX_AGENTS


def figure_data(
    topology: Topology,
    traces: Sequence[Trace],
    trigger_times: Mapping[str, Sequence[float]],
    t_end: float,
    t_sf: float,
    *,
    crashes: Mapping[str, float] | None = None,
    faults: FaultPlan | None = None,
    grid_points: int = GRID_POINTS,
) -> FigureData:
    """Build the figures' data of one run.

    Parameters
    ----------
    topology : the run's network (ids, gauge sigma, saturation D, the leader's target).
    traces : per agent in file order, its ``(t, x, u_hat)`` at every input change (from t = 0).
    trigger_times : agent id -> its broadcast instants.
    t_end, t_sf : the horizon and T_sf.
    crashes : agent id -> crash time (the run's reports); None: ``faults``' crashes, if any.
    faults : the run's fault plan, for the windows to shade.
    grid_points : the size of the uniform grid.
    """
    n, d = topology.n, topology.dimension
    if len(traces) != n or any(len(tr) == 0 for tr in traces):
        raise ValueError("figure_data needs one non-empty trace per agent")
    c = min(d, MAX_COMPONENTS)
    sat = float(topology.protocol.saturation)
    known = dict(crashes if crashes is not None else (faults.crashes if faults is not None else ()))
    crash = np.array([known.get(a, np.nan) for a in topology.agents], dtype=np.float64)
    crash[crash > t_end] = np.nan  # a crash after the horizon is none in this run
    t_all = np.fromiter((p[0] for tr in traces for p in tr), np.float64)
    x_all = np.array([p[1] for tr in traces for p in tr], dtype=np.float64).reshape(-1, d)
    u_all = np.array([p[2] for tr in traces for p in tr], dtype=np.float64).reshape(-1, d)
    offsets = np.cumsum([0] + [len(tr) for tr in traces])
    grid = np.linspace(0.0, t_end, grid_points)
    if n <= PAPER_MAX_AGENTS:  # every instant a curve bends, and every crash: exact curves
        grid = np.unique(np.concatenate([grid, t_all[t_all <= t_end], crash[crash <= t_end]]))
    idx = np.empty((n, grid.size), dtype=np.intp)
    for i in range(n):
        at = np.searchsorted(t_all[offsets[i] : offsets[i + 1]], grid, side="right") - 1
        idx[i] = offsets[i] + np.clip(at, 0, offsets[i + 1] - offsets[i] - 1)
    alive = ~(grid[None, :] > crash[:, None])  # NaN crash: alive throughout
    dt = grid[None, :] - t_all[idx]
    sigma = np.asarray(topology.sigma, dtype=np.float64)
    target = topology.consensus_target()
    live = alive.sum(axis=0)
    quantile = np.quantile if alive.all() else np.nanquantile  # NaN: a crashed agent
    states = np.empty((n, grid.size, c))
    bands = np.empty((len(QUANTILES), grid.size, c))
    input_bands = np.empty_like(bands)
    average = np.empty((grid.size, c))
    square = np.zeros((n, grid.size))
    saturated = np.zeros((n, grid.size), dtype=bool)
    for k in range(d):  # one component at a time: (n, m) arrays, whatever d
        u = u_all[idx, k]
        xk = x_all[idx, k] + np.clip(u, -sat, sat) * dt
        saturated |= np.abs(u) > sat
        z = np.where(alive, sigma[:, None] * xk, 0.0)
        mean = z.sum(axis=0) / live
        ref = mean if target is None else np.full(grid.size, target[k])
        square += np.where(alive, (z - ref) ** 2, 0.0)
        if k < c:
            states[:, :, k] = np.where(alive, xk, np.nan)
            average[:, k] = mean
            bands[:, :, k] = quantile(np.where(alive, z, np.nan), QUANTILES, axis=0)
            input_bands[:, :, k] = quantile(np.where(alive, sigma[:, None] * u, np.nan), QUANTILES, axis=0)
    counts = np.array([len(trigger_times[a]) for a in topology.agents])
    rank = np.argsort(-counts, kind="stable")
    per_row, edges, rates = _rates(topology.agents, trigger_times, rank, t_end)
    interval_edges, interval_counts, shortest = _intervals(topology.agents, trigger_times)
    return FigureData(
        name=topology.name,
        kind="leader-follower" if topology.leader_follower else "leaderless",
        agents=tuple(topology.agents), sigma=sigma, dimension=d, saturation=sat,
        t_end=float(t_end), t_sf=float(t_sf), grid=grid, states=states,
        gauged_bands=bands, gauge_average=average, disagreement=np.sqrt(square.max(axis=0)),
        input_bands=input_bands,
        saturated_fraction=(saturated & alive).sum(axis=0) / live,
        inputs=tuple(_steps(t_all[a:b], u_all[a:b, :c], crash[i], t_end)
                     for i, (a, b) in enumerate(itertools.pairwise(offsets))),
        trigger_times=tuple(np.asarray(trigger_times[a], dtype=np.float64) for a in topology.agents),
        rank=rank, per_row=per_row, rate_edges=edges, rates=rates,
        interval_edges=interval_edges, interval_counts=interval_counts, shortest=shortest,
        crashes=crash, crash_states=_crash_states(t_all, x_all, u_all, offsets, crash, sat, c),
        windows=fault_windows(faults, t_end),
        named=_named(rank, square[:, -1], alive[:, -1], crash),
    )  # fmt: skip


def _steps(times: FloatArray, u: FloatArray, crash: float, t_end: float) -> tuple[FloatArray, FloatArray]:
    """One agent's hat input as steps: edges (k+1,) and values (k, c), ending at ``crash`` or t_end."""
    end = t_end if np.isnan(crash) else min(crash, t_end)
    keep = times < end
    return np.append(times[keep], end), u[keep]


def _crash_states(
    t_all: FloatArray, x_all: FloatArray, u_all: FloatArray, offsets: IntArray, crash: FloatArray,
    sat: float, c: int,
) -> FloatArray:  # fmt: skip
    """x_i at its crash time, (n, c); NaN for the agents that did not crash."""
    out = np.full((crash.size, c), np.nan)
    for i in np.flatnonzero(~np.isnan(crash)):
        times = t_all[offsets[i] : offsets[i + 1]]
        k = offsets[i] + max(int(np.searchsorted(times, crash[i], side="right")) - 1, 0)
        out[i] = x_all[k, :c] + np.clip(u_all[k, :c], -sat, sat) * (crash[i] - t_all[k])
    return out


def _rates(
    agents: Sequence[str], trigger_times: Mapping[str, Sequence[float]], rank: IntArray, t_end: float
) -> tuple[int, FloatArray, FloatArray]:
    """(agents per row, time edges, broadcasts per agent per second (rows, RATE_BINS))."""
    n = len(agents)
    per_row = -(-n // RATE_ROWS)
    rows = -(-n // per_row)
    row_of = np.empty(n, dtype=np.intp)
    row_of[rank] = np.arange(n) // per_row
    edges = np.linspace(0.0, t_end, RATE_BINS + 1)
    times = np.concatenate([np.asarray(trigger_times[a], dtype=np.float64) for a in agents])
    which = np.repeat(row_of, [len(trigger_times[a]) for a in agents])
    counts, _, _ = np.histogram2d(which, times, bins=(np.arange(rows + 1) - 0.5, edges))
    size = np.bincount(row_of, minlength=rows)
    width = t_end / RATE_BINS if t_end > 0 else 1.0
    return per_row, edges, counts / (size[:, None] * width)


def _intervals(
    agents: Sequence[str], trigger_times: Mapping[str, Sequence[float]]
) -> tuple[FloatArray, FloatArray, float | None]:
    """The inter-event time histogram on log-spaced edges, and the shortest inter-event time."""
    gaps = np.concatenate([np.diff(np.asarray(trigger_times[a], dtype=np.float64)) for a in agents])
    gaps = gaps[gaps > 0]
    if gaps.size == 0:
        return np.empty(0), np.empty(0), None
    lo, hi = float(gaps.min()), float(gaps.max())
    edges = np.geomspace(lo / 1.05, hi * 1.05, INTERVAL_BINS + 1)
    counts, _ = np.histogram(gaps, bins=edges)
    return edges, counts.astype(np.float64), lo


def _named(rank: IntArray, final_square: FloatArray, alive_at_end: npt.NDArray[np.bool_],
           crash: FloatArray) -> tuple[tuple[int, str], ...]:  # fmt: skip
    """The busiest, the quietest, the farthest from agreement at t_end, the first to crash,
    each with why it is named (an agent picked twice is named once, with both reasons)."""
    picks = [(int(rank[0]), "busiest"), (int(rank[-1]), "quietest")]
    if alive_at_end.any():
        picks.append((int(np.argmax(np.where(alive_at_end, final_square, -1.0))), "farthest at t_end"))
    if not np.isnan(crash).all():
        picks.append((int(np.nanargmin(crash)), "first crash"))
    why: dict[int, list[str]] = {}
    for i, reason in picks:
        why.setdefault(i, []).append(reason)
    return tuple((i, ", ".join(reasons)) for i, reasons in why.items())
