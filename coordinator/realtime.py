"""The real-time clock: nobody sequences anything (docs/design.md, real time).

The clock driver of :class:`etswarm.coordinator.lifecycle.RunCoordinator`. Rules:

1. The start message carries ``t0``, a little ahead of now (so that no agent starts late),
   and the speed: sim time = speed (wall - t0) on every host.
2. No grants and no plans: each agent wakes at its own instants.
3. A crashed agent's report is answered by ``kill`` (it may die now); it is an expected
   absence from then on.
4. At the horizon's wall time the steps are over: the lifecycle stops the run and collects
   the summaries, which the agents send by themselves at their horizon.
5. The run's progress (``progress(t, broadcasts)``, the lifecycle's) is said from the
   watchdog's tick, at most every PROGRESS_EVERY_S: the sim time by rule 1 on the
   coordinator's clock, in [0, t_end], and BROADCASTS_UNSEEN for the broadcasts (the
   coordinator subscribes to no state).
"""

from __future__ import annotations

from typing import Unpack

from etswarm.bus.messages import GrantMsg, encode
from etswarm.bus.transport import Bus
from etswarm.coordinator.lifecycle import RunCoordinator
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.spec import BROADCASTS_UNSEEN, CoordinatorOptions, StartFields, crashes_of
from etswarm.topology.model import Topology

PROGRESS_EVERY_S = 0.1  # the progress is said at most ten times a second


def start_lead(n: int) -> float:
    """How far ahead of now t0 is set: enough for the start message to reach every agent and
    for each to broadcast x(0) and hear its neighbours' (measured: ~1 ms per agent here)."""
    return 0.5 + 0.01 * n


class RealtimeClock:
    """The coordinator's part on the real-time clock (rules at the top of this module)."""

    clock_name = "realtime"

    def __init__(
        self, topology: Topology, t_end: float, speed: float, crashes: tuple[tuple[str, float], ...]
    ) -> None:
        self.topology = topology
        self.t_end = t_end
        self.speed = speed
        self._crashing = {topology.index(a) for a, _ in crashes}
        self.plans = 0
        self.kills = 0
        self.step_walls: list[float] = []
        self.round_sizes: list[int] = []
        self.t0: float | None = None
        self._said_at = -float("inf")  # when the progress was last said (monotonic)

    @property
    def grants(self) -> int:
        """Messages on the clock keys: only the kills of crashed agents."""
        return self.kills

    def attach(self, run: RunCoordinator) -> None:
        self.run = run

    def start_fields(self) -> StartFields:
        """Rule 1."""
        self.t0 = self.run.clock.wall() + start_lead(self.topology.n)
        return {"t0": self.t0, "speed": self.speed}

    def begin(self) -> None:
        self._end_wall = (self.t0 or 0.0) + self.t_end / self.speed

    def tick(self) -> None:
        """Rule 4; until then the run progresses by the clock alone, and says so (rule 5)."""
        wall = self.run.clock.wall()
        over = wall >= self._end_wall
        self._say(wall, over)
        if over:
            self.run.steps_over()
        else:
            self.run.progressed()

    def _say(self, wall: float, last: bool) -> None:
        """Rule 5 (``last``: the horizon's wall time has come, said whenever it was last)."""
        progress, now = self.run.progress, self.run.clock.monotonic()
        if progress is None or (not last and now - self._said_at < PROGRESS_EVERY_S):
            return
        self._said_at = now
        t0 = self.t0 if self.t0 is not None else wall
        progress(min(self.t_end, max(0.0, self.speed * (wall - t0))), BROADCASTS_UNSEEN)

    def on_crash_report(self, agent: int) -> bool:
        """Rule 3."""
        if agent not in self._crashing:
            return False
        self._crashing.discard(agent)
        name = self.topology.agents[agent]
        msg = GrantMsg(step=0, agent=name, kind="kill", t=0.0, seq=0, wall=self.run.clock.wall())
        self.run.bus.publish(self.run.keys.clock(name), encode(msg))
        self.kills += 1
        return True

    def stalled(self, limit: float) -> str:
        return f"the real-time run made no progress for {limit:g} s"


def RealtimeCoordinator(
    bus: Bus, spec: RunRequest, *, speed: float = 1.0, **options: Unpack[CoordinatorOptions]
) -> RunCoordinator:
    """The coordinator of a real-time run: the lifecycle with a :class:`RealtimeClock`.
    ``options``: :class:`RunCoordinator`'s."""
    driver = RealtimeClock(spec.topology, spec.t_end, speed, crashes_of(spec.faults))
    return RunCoordinator(bus, spec, driver, **options)
