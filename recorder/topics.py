"""The recording's topics and times: the same names on every run, and the sim time as log time.

Topics hold no run id (the run id is in the ``etswarm.run`` metadata), so a Foxglove or
PlotJuggler layout made on one run opens the next; the live view uses the same names:

::

    /agent/<id>/state      a broadcast of agent id (counted): StateMsg + sigma_x_hat
    /agent/<id>/plan       agent id's answers on the virtual clock
    /agent/<id>/summary    its end-of-run report
    /agent/<id>/timing     derived: its summary's counts and timing, at its end
    /agent/<id>/x          derived: x_i at each input change, replayed through the law
    /coordinator/grant     every grant (clock/<id>), with ``to``: the id in the key
    /coordinator/control   start, stop, done
    /fault_records         every fault record (agent/<id>/fault), with ``receiver``
    /swarm, /faults        derived: what the live view shows (consensus error, fault totals)
    /log                   foxglove.Log: what the recorder knows (refusals, verification, ...)
                           and the agents' own lines (agent/<id>/log)
    <topic>/rejected       a message refused on that topic's key, with the key

Recordings made before these names (``etswarm/<run-id>/agent/<id>/state``) are still read.
"""

from __future__ import annotations

from etswarm.bus.keys import PREFIX, KeyParts

GRANTS = "/coordinator/grant"
CONTROL = "/coordinator/control"
FAULT_RECORDS = "/fault_records"
SWARM = "/swarm"
FAULTS = "/faults"
LOG = "/log"


def agent_topic(agent: str, what: str) -> str:
    return f"/agent/{agent}/{what}"


def topic_of(parts: KeyParts) -> str:
    """The channel of an accepted message on a key of the run (state, plan, summary, fault,
    clock, control)."""
    if parts.kind == "clock":
        return GRANTS
    if parts.kind == "control":
        return CONTROL
    if parts.kind == "fault":
        return FAULT_RECORDS
    return agent_topic(parts.agent or "", parts.kind)


def rejected_topic(parts: KeyParts) -> str:
    """The channel of a refused message: ``<topic>/rejected`` (a fault record, an agent's log
    line: its agent's, ``/agent/<id>/fault/rejected``, ``/agent/<id>/log/rejected``)."""
    if parts.kind in ("fault", "log"):
        return agent_topic(parts.agent or "", parts.kind) + "/rejected"
    return topic_of(parts) + "/rejected"


def agent_of_topic(topic: str) -> str | None:
    """The agent an agent's topic names: ``/agent/<id>/...``, or an older recording's
    ``etswarm/<run-id>/agent/<id>/...``; None for any other topic."""
    parts = topic.split("/")
    if len(parts) == 4 and parts[0] == "" and parts[1] == "agent":
        return parts[2] or None
    if len(parts) == 5 and parts[0] == PREFIX and parts[2] == "agent":
        return parts[3] or None
    return None


def group_of_topic(topic: str, agents: frozenset[str]) -> str:
    """The topic with its agent id as ``*`` (``/agent/*/state``), for grouping many agents."""
    parts = topic.split("/")
    for k in range(1, len(parts)):
        if parts[k - 1] in ("agent", "clock") and parts[k] in agents:
            parts[k] = "*"
            break
    return "/".join(parts)


def sim_ns(t: float, t_end: float) -> int:
    """A sim time as MCAP nanoseconds, clamped into the run's [0, t_end] (a time outside it
    comes only from a member that lies, and stays in the message's own field)."""
    return int(min(max(t, 0.0), t_end) * 1e9)
