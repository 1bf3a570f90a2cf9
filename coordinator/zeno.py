"""What a run that ran out of its event budget says (docs/design.md, Trigger laws: Zeno).

A law that is not Zeno-free (a time-dependent threshold shrinking faster than the network
converges) fires ever faster, and no machine follows it to its horizon: the sequencer's event
budget (``--max-events``) ends the run. :class:`ZenoBudget` is that end, with what a user needs to
see it: the law, the agent whose inter-event times collapsed (the one with most broadcasts), the
sim time from which they had (half of its broadcasts came after it), its last inter-event time,
and where the run had got to. Law-blind: it reads trigger times, nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence

from etswarm.coordinator.sequencer import EventBudgetExceeded


class ZenoBudget(EventBudgetExceeded):
    """The event budget ran out before the horizon; the message is one line (see the module)."""

    def __init__(
        self, law: str, budget: int, t_end: float, t_reached: float, agent: str, broadcasts: int,
        t_collapse: float | None, last_gap: float | None,
    ) -> None:  # fmt: skip
        self.law, self.budget, self.t_end, self.t_reached = law, budget, t_end, t_reached
        self.agent, self.broadcasts, self.t_collapse, self.last_gap = agent, broadcasts, t_collapse, last_gap
        where = "" if t_collapse is None else f", half of them after t = {t_collapse:.6g}"
        gap = "" if last_gap is None else f", the last {last_gap:.2g} s apart"
        super().__init__(
            f"{law}: more than {budget} events before t = {t_end:g} (the run had reached t = "
            f"{t_reached:.6g}): agent '{agent}' fired {broadcasts} times{where}{gap}: its inter-event "
            "times collapsed (Zeno), or the budget is too small for this network; raise --max-events "
            "if the network really needs them"
        )

    def as_dict(self) -> dict[str, object]:
        """The facts, for ``compare --json``."""
        return {
            "agent": self.agent, "broadcasts": self.broadcasts, "t_collapse": self.t_collapse,
            "last_inter_event": self.last_gap, "t_reached": self.t_reached, "budget": self.budget,
        }  # fmt: skip


def pile_up(trigger_times: Sequence[Sequence[float]]) -> tuple[int, float | None, float | None]:
    """The agent with the most broadcasts (the first of equals), the median of its trigger times
    (None with none) and its last inter-event time (None with fewer than two)."""
    busiest = max(range(len(trigger_times)), key=lambda i: len(trigger_times[i]))
    times = trigger_times[busiest]
    half = times[len(times) // 2] if times else None
    gap = times[-1] - times[-2] if len(times) >= 2 else None
    return busiest, half, gap


def zeno_budget(
    law: str, budget: int, t_end: float, t_reached: float, agents: Sequence[str],
    trigger_times: Sequence[Sequence[float]],
) -> ZenoBudget:  # fmt: skip
    """The :class:`ZenoBudget` of a run whose agents had these trigger times (file order)."""
    i, half, gap = pile_up(trigger_times)
    return ZenoBudget(law, budget, t_end, t_reached, agents[i], len(trigger_times[i]), half, gap)
