"""The one acceptance rule for a neighbour's state broadcast: the core, the agent shell and the
recorder all judge a copy by it, so that only real broadcasts are applied and counted."""

from __future__ import annotations

import math
from collections.abc import Sequence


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
    if not all(map(math.isfinite, x_hat)):
        return "x_hat is not finite"
    if seq <= last_seq:
        return f"seq {seq} not above the last seen, {last_seq}"
    if t is not None and not (not_before <= t <= t_end):
        return f"sim time {t!r} outside [{not_before!r}, {t_end!r}]"
    return None
