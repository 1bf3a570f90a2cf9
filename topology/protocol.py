"""The protocol parameters, apart from the network data so that agents import no numpy."""

from __future__ import annotations

from typing import Literal, NamedTuple

GainRule = Literal["paper", "local"]


class Protocol(NamedTuple):
    """Protocol parameters shared by every agent (paper, Theorems 1 and 3).

    ``saturation`` is the level Delta of ``sat_Delta``; ``rho``, ``delta``, ``beta``, ``theta``
    and ``psi0`` are the trigger parameters of eqs. (9)-(10); ``gain`` selects varpi/omega.
    """

    saturation: float
    rho: float
    delta: float
    beta: float
    theta: float
    psi0: float
    gain: GainRule = "paper"
