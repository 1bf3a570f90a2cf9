"""The one mapping between an agent's report (:class:`etswarm.agents.core.AgentReport`) and its summary
message on the wire (:class:`etswarm.bus.messages.SummaryMsg`): the report's fields travel by name.

The agent builds the message's fields without the model (an agent process imports no pydantic,
:mod:`etswarm.bus.wire`); the coordinator validates them as a ``SummaryMsg`` (a test holds
:data:`etswarm.bus.wire.SUMMARY_FIELDS` to the model's fields and defaults).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from etswarm.agents.report import AgentReport
from etswarm.bus.wire import REQUIRED, SUMMARY_FIELDS

if TYPE_CHECKING:
    from etswarm.bus.messages import SummaryMsg

# Every field of the report but the agent, whose id is the summary's key, never a payload field.
REPORT_FIELDS = tuple(name for name in AgentReport.FIELDS if name != "agent")


def summary_fields(report: AgentReport, **shell: object) -> dict[str, object]:
    """The summary of ``report``, with what the shell adds (pid, timing, memory, links, wall):
    every field of a ``SummaryMsg``, in its order, the defaults filled in."""
    fields = {name: getattr(report, name) for name in REPORT_FIELDS}
    fields["since_saturation"] = [[t, *x, *s] for t, x, s in report.since_saturation]
    fields.update(shell)  # the shell's counts win (its rejections include the wire's)
    wrong = (set(fields) ^ set(SUMMARY_FIELDS)) - {n for n, d in SUMMARY_FIELDS.items() if d is not REQUIRED}
    if wrong:  # a bug of this module's callers: a field the summary has not, or one missing
        raise TypeError(f"summary fields wrong: {', '.join(sorted(wrong))}")
    return {name: fields.get(name, default) for name, default in SUMMARY_FIELDS.items()}


def report_of(agent: str, msg: SummaryMsg) -> AgentReport:
    """``agent``'s report as its summary message carries it."""
    fields = {name: getattr(msg, name) for name in REPORT_FIELDS}
    d = len(msg.final_state)
    rows = msg.since_saturation
    fields["since_saturation"] = [(r[0], tuple(r[1 : 1 + d]), tuple(r[1 + d :])) for r in rows]
    fields["trigger_times"] = list(msg.trigger_times)
    fields["final_state"] = list(msg.final_state)
    return AgentReport(agent=agent, **fields)
