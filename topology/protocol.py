"""The protocol parameters, apart from the network data so that agents import no numpy."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

GainRule = Literal["paper", "local"]


@dataclass(frozen=True)
class Protocol:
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
