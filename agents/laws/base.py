"""The trigger-law seam: what the agent core asks of a triggering law, and what a law promises.

A law owns its internal variable (psi for the paper's dynamic law, none for the others), its
trigger function F on an interval of constant input, and F's exact next crossing. The core
(:mod:`etswarm.agents.core`) tells it every event that touches the agent, in time order, and asks
it for the next firing; everything else (the runtime and its faults, the sequencer, the clocks,
the recorder, the verifier, the live view) sees only broadcasts and plans, never the law.

Rules (the core keeps the first three; a law keeps the rest):

1. ``start_interval(t_ref, a, b, c, g)`` opens an interval of constant input at sim time
   ``t_ref``: at every input change (a neighbour's copy applied, ``begin``) and after each of
   the agent's own broadcasts. On it ``||e(tau)||^2 = a tau^2 + b tau + c`` for ``t = t_ref + tau``
   (``e = x_hat - x``) and ``g = rho u_hat . sat_D(u_hat)`` is constant. Times never go back.
2. ``advance(tau)`` flows the law's internal variable by ``tau > 0`` within the interval, before
   the next ``start_interval`` and before the report. A law without one ignores it.
3. ``fired(t)`` tells the law of the agent's own broadcast at ``t`` (the one at t = 0 included),
   before the interval that follows it opens.
4. ``next_trigger(t_end)`` is the law's next firing on the current interval, exact to the float:
   the first float ``t >= t_ref`` at which the law's F is positive (the float below it is not),
   or a grid instant computed as ``k * h``; ``t_ref`` itself when F is already positive there (a
   neighbour's copy can do that); ``math.inf`` when there is none at or before ``t_end``. It does
   not change the law: asking twice gives the same answer.
5. ``earliest_fire(t, reach)`` is a lower bound on the agent's next firing made by this law,
   valid whatever its neighbours broadcast from ``t`` on (``t`` at least the interval's
   ``t_ref``): any sequence of input changes after ``t``, at any times, leaves every firing of
   this law at or after the bound, and the bound is at most ``next_trigger``. ``reach``
   (:class:`etswarm.agents.lookahead.Reach`, or None when the core cannot say) is how far the
   error and the input can move meanwhile. It is what a clock may use to let agents run ahead
   without waiting for each other (the virtual clock's batches). A law without lookahead says
   ``t`` itself (the base class's answer, correct for every law); a law may give a later bound
   only with a proof in its docstring.
6. ``restart_due()`` and ``restart()`` are for clocks that fire late (real time): a law whose
   internal variable a late firing can push out of its invariant (psi <= 0) says so, and is set
   back to its initial value (core rule 9). A law without one is never due.
7. ``internal()`` is the internal variable for the agent's report (psi), or None.

A law is a plain class (compiled with the kernel: its calls are native, no interpreted frame on
the hot path) and is never shared between agents.
"""

from __future__ import annotations

from etswarm.agents.lookahead import Reach


class TriggerLaw:
    """The base of every law: no internal variable, no lookahead (rules at the top of this module)."""

    def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
        """Rule 1: an interval of constant input opens at ``t_ref``."""
        raise NotImplementedError

    def advance(self, tau: float) -> None:
        """Rule 2: flow the internal variable by ``tau`` (none here)."""

    def fired(self, t: float) -> None:
        """Rule 3: the agent broadcast at ``t``."""

    def next_trigger(self, t_end: float) -> float:
        """Rule 4: the next firing on the current interval, or ``math.inf``."""
        raise NotImplementedError

    def earliest_fire(self, t: float, reach: Reach | None = None) -> float:
        """Rule 5: a lower bound on the next firing whatever the neighbours broadcast from ``t``
        on; without lookahead, ``t`` itself."""
        return t

    def restart_due(self) -> bool:
        """Rule 6: whether a late firing left the internal variable out of its invariant."""
        return False

    def restart(self) -> None:
        """Rule 6: set the internal variable back to its initial value (nothing here)."""

    def internal(self) -> float | None:
        """Rule 7: the internal variable (psi), or None."""
        return None
