"""The parts a run's coordinator is built from and what it returns: what the run is
(:class:`RunRequest`), how long each phase may stall (:class:`Waits`), the outcome."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypedDict

from etswarm.agents.report import AgentReport
from etswarm.bus.clock import Clock
from etswarm.bus.messages import SummaryMsg
from etswarm.coordinator.request import RunRequest

if TYPE_CHECKING:
    from etswarm.agents.config import ConfigDict
    from etswarm.faults.plan import FaultPlan, PlanDocument
    from etswarm.recorder.records import Verdict

Progress = Callable[[float, int], None]  # (sim time, broadcasts so far), on the terminal
BROADCASTS_UNSEEN = -1  # a Progress's broadcasts when they are not known (the real-time clock)


def plan_document(faults: FaultPlan | None) -> PlanDocument | None:
    """A fault plan as plain data, if it does anything."""
    return faults.to_dict() if faults is not None and faults.active else None


def crashes_of(faults: FaultPlan | None) -> tuple[tuple[str, float], ...]:
    """The crashes of a fault plan: the clock driver's events."""
    return tuple(faults.crashes) if faults is not None else ()


class CoordinatorOptions(TypedDict, total=False):
    """The keyword arguments of :class:`RunCoordinator` beyond its bus, request and driver."""

    waits: Waits | None
    expect_recorder: bool
    progress: Progress | None
    clock: Clock | None


class StartFields(TypedDict, total=False):
    """What a clock's ``control`` start carries beyond the kind: the real-time clock's t0 and speed."""

    t0: float
    speed: float


class ConfigDocument(TypedDict):
    """What ``config/<id>`` serves one agent (:func:`config_document`)."""

    config: ConfigDict
    x0: list[float]
    ranks: dict[str, int]
    agents: list[str]
    faults: PlanDocument | None
    max_silence: float | None
    clock: str
    speed: float


@dataclass(frozen=True)
class Waits:
    """How long each phase may go without progress before the run fails (seconds)."""

    join: float = 60.0
    step: float = 20.0


class RunFailed(RuntimeError):
    """The distributed run cannot go on; the message names the agent and the reason."""


@dataclass
class CoordinatorOutcome:
    """What the coordinator learned: agent summaries and the control traffic it saw."""

    reports: list[AgentReport]
    summaries: dict[str, SummaryMsg]
    grants: int
    plans: int
    control: int
    wall_seconds: float
    recorder_report: Verdict | None = None
    step_walls: list[float] = field(default_factory=list)
    round_sizes: list[int] = field(default_factory=list)  # virtual clock: the events of each round
    started: float = 0.0
    # (monotonic time, the swarm's CPU seconds or None) when the run reached "join" (every member
    # joined), "events" (the virtual clock's start over: every initial plan in) and "stop"
    marks: dict[str, tuple[float, float | None]] = field(default_factory=dict)
    crashed: dict[str, float] = field(default_factory=dict)

    def _mark(self, name: str, default: str = "") -> tuple[float, float | None]:
        return self.marks.get(name) or self.marks.get(default) or (self.started, None)

    @property
    def join_seconds(self) -> float:
        return self._mark("join")[0] - self.started

    @property
    def start_seconds(self) -> float | None:
        """The virtual clock's start (the initial broadcasts and plans, no event); else None."""
        return self._mark("events")[0] - self._mark("join")[0] if "events" in self.marks else None

    @property
    def start_cpu_seconds(self) -> float | None:
        return cpu_between(self._mark("join"), self._mark("events")) if "events" in self.marks else None

    @property
    def steps_seconds(self) -> float:
        """The events: from the end of the start (real time: from the join) to the stop."""
        return self._mark("stop")[0] - self._mark("events", "join")[0]

    @property
    def steps_cpu_seconds(self) -> float | None:
        """CPU of every process of the swarm in the events."""
        return cpu_between(self._mark("events", "join"), self._mark("stop"))


def cpu_between(a: tuple[float, float | None], b: tuple[float, float | None]) -> float | None:
    """The swarm's CPU seconds between two marks (None without a probe)."""
    return None if a[1] is None or b[1] is None else b[1] - a[1]


def config_document(spec: RunRequest, i: int, clock: str, speed: float) -> ConfigDocument:
    """What ``config/<id>`` serves agent ``i``: its row of the topology (with the run's t_end),
    x0, its neighbours' ranks, the agents, the fault plan, the keepalive and the clock."""
    from etswarm.agents.config import agent_config

    topology = spec.topology
    cfg = agent_config(topology, i, spec.t_end)
    index = {a: k for k, a in enumerate(topology.agents)}
    return {
        "config": cfg.to_dict(),
        "x0": [float(v) for v in spec.x0[i]],
        "ranks": {j: index[j] for j in cfg.neighbours},
        "agents": list(topology.agents),
        "faults": plan_document(spec.faults),
        "max_silence": spec.max_silence,
        "clock": clock,
        "speed": speed,
    }


def launcher_stopped(frozen: float, lease: float, exc: RunFailed) -> RunFailed:
    """``exc``, or, if this process went ``frozen`` seconds without its watchdog's beat (more than
    half the zenoh ``lease``: SIGSTOP, a frozen machine), that as the cause: the members that
    then lost their router and coordinator are its consequence, not the agents' fault."""
    if frozen <= lease / 2:
        return exc
    import os

    return RunFailed(
        f"this launcher (the coordinator and its router, pid {os.getpid()}) was stopped or starved "
        f"for {frozen:.0f} s (SIGSTOP? past half the zenoh lease of {lease:g} s), and the run's "
        f"members lost it: {exc}"
    )
