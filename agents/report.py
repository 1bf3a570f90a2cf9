"""What an agent knows of its own run at its end: :class:`AgentReport` (docs/design.md, the
per-agent parts of the summary), and its state at any time after its last saturation."""

from __future__ import annotations

import bisect
import itertools
from array import array
from typing import ClassVar

from etswarm.agents.config import Vector

FlowPoint = tuple[float, Vector, Vector]  # (t, x, s = sat(u_hat)) at an input change


class AgentReport:
    """What an agent knows of its own run (docs/design.md, per-agent parts of the summary).

    A plain class, not a dataclass: ``dataclasses`` imports ``inspect``, 1.3 MiB of every
    agent process's own memory. Reports are equal when all of :data:`FIELDS` are.
    """

    FIELDS: ClassVar[tuple[str, ...]] = (
        "agent", "broadcasts", "trigger_times", "final_state", "psi", "saturated_until", "rejected",
        "received", "keepalives", "psi_restarts", "finished_at", "since_saturation", "crashed",
    )  # fmt: skip

    def __init__(
        self, agent: str, broadcasts: int, trigger_times: list[float], final_state: list[float],
        psi: float | None, saturated_until: float, rejected: int, received: int, keepalives: int = 0,
        psi_restarts: int = 0, finished_at: float = 0.0, since_saturation: list[FlowPoint] | None = None,
        crashed: float | None = None,
    ) -> None:  # fmt: skip
        self.agent = agent
        self.broadcasts = broadcasts
        self.trigger_times = trigger_times
        self.final_state = final_state
        self.psi = psi
        self.saturated_until = saturated_until
        self.rejected = rejected
        self.received = received
        self.keepalives = keepalives
        self.psi_restarts = psi_restarts
        self.finished_at = finished_at  # the horizon, or the crash time
        self.since_saturation: list[FlowPoint] = [] if since_saturation is None else since_saturation
        self.crashed = crashed

    def __eq__(self, other: object) -> bool:
        return isinstance(other, AgentReport) and all(
            getattr(self, name) == getattr(other, name) for name in self.FIELDS
        )

    def __repr__(self) -> str:
        return f"AgentReport({', '.join(f'{name}={getattr(self, name)!r}' for name in self.FIELDS)})"

    @property
    def min_inter_event(self) -> float | None:
        """Shortest time between two consecutive broadcasts (None with fewer than two)."""
        t = self.trigger_times
        return min((b - a for a, b in itertools.pairwise(t)), default=None)


def state_at(report: AgentReport, t: float) -> list[float]:
    """The agent's state at ``t`` (from its own ``saturated_until`` on), exactly as the core
    would have flowed to it; its final state from ``finished_at`` on."""
    points = report.since_saturation
    if t >= report.finished_at or not points:
        return list(report.final_state)
    k = bisect.bisect_right(points, t, key=lambda p: p[0]) - 1
    t_k, x, s = points[max(k, 0)]
    tau = t - t_k
    return [xv + sv * tau for xv, sv in zip(x, s, strict=True)] if tau > 0.0 else list(x)


def flow_points(record: array[float], d: int) -> list[tuple[float, Vector, Vector]]:
    """A record of ``[t, *v, *w]`` rows as ``(t, v, w)`` tuples."""
    width = 1 + 2 * d
    return [
        (record[k], tuple(record[k + 1 : k + 1 + d]), tuple(record[k + 1 + d : k + width]))
        for k in range(0, len(record), width)
    ]
