"""The acceptance rules of a run's messages, pure: the core, the agent shell, the coordinator
and the recorder each judge a message by the same function, so that what one of them takes
the others take too.

- :func:`refuse_state`: a neighbour's state broadcast, so that only real broadcasts are applied
  and counted; :func:`refuse_wire_state` is it off the wire (the receivers' shells, the recorder,
  the live view), where a sender's broadcasts arrive every one and in order, so the seq must be
  exactly the next: one that skips ahead, repeats or goes back is the sender's violation.
- :func:`refuse_summary`: an agent's end-of-run summary (the coordinator and the recorder), so
  that both verify against the same summary of every agent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

# How much earlier than the run's own wall time a real-time agent may report its horizon or
# its crash: the offset between two hosts' clocks (NTP keeps it to milliseconds).
REPORT_LEAD_S = 0.5


def refuse_state(
    seq: int,
    x_hat: Sequence[float],
    *,
    dimension: int | None,
    last_seq: int,
    t: float | None = None,
    not_before: float = -math.inf,
    t_end: float = math.inf,
) -> str | None:
    """Why a broadcast ``(seq, t, x_hat)`` cannot be accepted, or None when it can.

    It must carry ``dimension`` finite numbers (None: any length), a seq above ``last_seq``
    (the last accepted from that sender) and, when its stamp ``t`` is given, a sim time in
    ``[not_before, t_end]``.
    """
    if dimension is not None and len(x_hat) != dimension:
        return f"x_hat has {len(x_hat)} entries, the network has d = {dimension}"
    for value in x_hat:  # a loop, not all(map(...)): the compiled kernel calls isfinite in C
        if not math.isfinite(value):
            return "x_hat is not finite"
    if seq <= last_seq:
        return f"seq {seq} not above the last seen, {last_seq}"
    if t is not None and not (not_before <= t <= t_end):
        return f"sim time {t!r} outside [{not_before!r}, {t_end!r}]"
    return None


def refuse_wire_state(
    seq: int,
    x_hat: Sequence[float],
    *,
    dimension: int | None,
    last_seq: int,
    t: float | None = None,
    not_before: float = -math.inf,
    t_end: float = math.inf,
) -> str | None:
    """:func:`refuse_state` for a broadcast as it comes off the wire, where nothing is lost or
    reordered (reliable, one publisher per key): its seq must also be ``last_seq + 1``. A seq far
    ahead used to be taken, after which every genuine broadcast of that sender was refused as
    "not above" and the run stalled waiting for its honest neighbours (issue 29); refused here,
    it changes nothing, and the sender's next genuine broadcast is taken."""
    why = refuse_state(seq, x_hat, dimension=dimension, last_seq=last_seq, t=t, not_before=not_before,
                       t_end=t_end)  # fmt: skip
    if why is None and seq != last_seq + 1:
        return f"seq {seq} skips ahead of the next, {last_seq + 1} (the sender's own violation)"
    return why


def state_acceptable(seq: int, x_hat: tuple[float, ...], dimension: int, last_seq: int) -> bool:
    """``refuse_state(seq, x_hat, dimension=dimension, last_seq=last_seq) is None``, without the
    reason: the core's test of every copy it is given (a typed loop the kernel runs in C)."""
    if len(x_hat) != dimension or seq <= last_seq:
        return False
    for k in range(len(x_hat)):  # noqa: SIM110 (a loop, not all(...): a generator is a Python object)
        if not math.isfinite(x_hat[k]):
            return False
    return True


class SummaryFields(Protocol):
    """What :func:`refuse_summary` reads of a summary (``etswarm.bus.messages.SummaryMsg`` has it)."""

    @property
    def broadcasts(self) -> int: ...
    @property
    def trigger_times(self) -> Sequence[float]: ...
    @property
    def final_state(self) -> Sequence[float]: ...
    @property
    def since_saturation(self) -> Sequence[Sequence[float]]: ...
    @property
    def crashed(self) -> float | None: ...


def come(t: float, *, t0: float | None, speed: float, wall: float) -> bool:
    """Real-time clock: whether sim time ``t`` has come at wall time ``wall`` (sim time is
    ``speed (wall - t0)``; None: not started), allowing :data:`REPORT_LEAD_S` for the offset
    of the reporting host's clock."""
    return t0 is not None and wall >= t0 + t / speed - REPORT_LEAD_S


def refuse_summary(
    msg: SummaryFields,
    *,
    dimension: int | None,
    t_end: float,
    taken: bool,
    stopped: bool,
    crash_at: float | None,
    crash_due: bool,
) -> str | None:
    """Why an agent's summary cannot be taken, or None when it can.

    One summary per agent: the first taken counts (``taken``: one is in already). It must be
    in the network's ``dimension`` (its final state and every state since its last saturation)
    with one trigger time per broadcast. A summary without ``crashed`` is taken only once the
    run is ``stopped`` (``control`` stop is out or, on the real-time clock, the horizon has
    come); a crash summary only from an agent the fault plan crashes (at ``crash_at``), with a
    crash time in ``[crash_at, t_end]``, once its crash is due (``crash_due``: granted on the
    virtual clock, come on the real-time clock).
    """
    if taken:
        return "a second summary of this agent (the first one taken counts)"
    d = len(msg.final_state)
    if dimension is not None and d != dimension:
        return f"final_state has {d} entries, the network has d = {dimension}"
    if len(msg.trigger_times) != msg.broadcasts:
        return f"{msg.broadcasts} broadcasts but {len(msg.trigger_times)} trigger times"
    width = 1 + 2 * d
    for k, row in enumerate(msg.since_saturation):
        if len(row) != width:
            return f"since_saturation row {k} has {len(row)} entries, not 1 + 2 d = {width}"
    if msg.crashed is None:
        return None if stopped else "a summary before the stop (only a crash is reported earlier)"
    if crash_at is None:
        return "a crash summary, but the fault plan crashes no such agent"
    if not (crash_at <= msg.crashed <= t_end):
        return f"crash time {msg.crashed!r} outside [{crash_at!r}, {t_end!r}]"
    if not crash_due:
        return "a crash summary before its crash is due"
    return None
