"""The one mapping between an agent's report (:class:`agents.core.AgentReport`) and its summary
message on the wire (:class:`bus.messages.SummaryMsg`): the report's fields travel by name."""

from __future__ import annotations

import dataclasses
from typing import Any

from agents.core import AgentReport
from bus.messages import SummaryMsg

# Every field of the report but the agent, whose id is the summary's key, never a payload field.
REPORT_FIELDS = tuple(f.name for f in dataclasses.fields(AgentReport) if f.name != "agent")


def summary_message(report: AgentReport, **shell: Any) -> SummaryMsg:
    """The summary of ``report``, with what the shell adds (pid, timing, memory, links, wall)."""
    fields = {name: getattr(report, name) for name in REPORT_FIELDS}
    fields["since_saturation"] = [[t, *x, *s] for t, x, s in report.since_saturation]
    fields.update(shell)  # the shell's counts win (its rejections include the wire's)
    return SummaryMsg(**fields)


def report_of(agent: str, msg: SummaryMsg) -> AgentReport:
    """``agent``'s report as its summary message carries it."""
    fields = {name: getattr(msg, name) for name in REPORT_FIELDS}
    d = len(msg.final_state)
    rows = msg.since_saturation
    fields["since_saturation"] = [(r[0], tuple(r[1 : 1 + d]), tuple(r[1 + d :])) for r in rows]
    fields["trigger_times"] = list(msg.trigger_times)
    fields["final_state"] = list(msg.final_state)
    return AgentReport(agent=agent, **fields)
