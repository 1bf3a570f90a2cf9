"""An agent's log lines on the wire (``agent/<id>/log``), for the recording's ``/log``: bounded.

Rules:

1. Each line the agent logs during the run (a message it refused and why, the id it claimed)
   is published as it is logged, packed by :func:`etswarm.bus.wire.encode_log`: its sim time (None
   before the start), its level (``info``, ``warning``, ``error``) and its text, cut to
   MAX_LOG_TEXT characters. What the process prints on stderr (its log file) is unchanged.
2. At most MAX_LOG_LINES lines a run are sent; the ones past them are only counted, and
   :meth:`AgentLog.close` (just before the summary) sends one last line saying how many were
   not sent. So an agent sends at most MAX_LOG_LINES + 1 lines, whatever it is fed (a flood of
   garbage from a neighbour costs it a count, not a message each).
3. Nobody answers a log line: a line published before the recorder joins is not recorded.
"""

from __future__ import annotations

from etswarm.bus.transport import Bus
from etswarm.bus.wire import MAX_LOG_LINES, encode_log


class AgentLog:
    """One agent's log lines on ``key`` (rules at the top of this module)."""

    def __init__(self, bus: Bus, key: str) -> None:
        self.bus = bus
        self.key = key
        self.sent = 0
        self.unsent = 0  # lines past MAX_LOG_LINES, counted only
        self._closed = False

    def line(self, level: str, text: str, t: float | None = None) -> None:
        """Rule 1, within rule 2's bound."""
        if self.sent >= MAX_LOG_LINES:
            self.unsent += 1
            return
        self.sent += 1
        self.bus.publish(self.key, encode_log(t, level, text))

    def close(self, t: float | None = None) -> None:
        """Rule 2: the line for the lines not sent, once (and only if there are any)."""
        if self.unsent and not self._closed:
            lines = "line" if self.unsent == 1 else "lines"
            self.bus.publish(self.key, encode_log(t, "warning", f"{self.unsent} more {lines} not sent"))
        self._closed = True
