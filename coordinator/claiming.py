"""The coordinator's side of claims (:mod:`etswarm.coordinator.claims`, the pure rules): the
``claim`` queryables and the claimers' tokens.

A claiming process (``etswarm agent --claim``) first declares ``alive/claimer/<nonce>``, then asks
``claim/<nonce>``: its id is held while that token lives (the process is alive and connected) and
freed the moment it goes, unless the agent joined. ``claim`` alone (no nonce: an older client)
gets a leased claim.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from etswarm.coordinator.lifecycle import RunCoordinator


class ClaimDesk:
    """Serves a run's claims (module docstring)."""

    def __init__(self, run: RunCoordinator) -> None:
        self.run = run
        self._prefix = f"{run.keys.claim}/"

    def serve(self) -> None:
        run = self.run
        run.bus.serve(run.keys.claim, self._reply)
        run.bus.serve(f"{run.keys.claim}/*", self._reply)
        run.bus.watch_tokens(run.keys.alive("claimer", "*"), run.guarded(self._on_claimer))

    def _reply(self, key: str) -> tuple[bool, bytes]:
        """An agent id for a process that does not know its own."""
        from etswarm.coordinator.lifecycle import Phase

        run = self.run
        claimer = key[len(self._prefix) :] if key.startswith(self._prefix) else None
        with run.lock:
            agent = run.claims.claim(run.clock.monotonic(), claimer) if run.phase == Phase.JOIN else None
        if agent is None:
            return False, f"no agent of run '{run.keys.run_id}' is left to claim".encode()
        return True, agent.encode()

    def _on_claimer(self, key: str, alive: bool) -> None:
        if not alive:
            self.run.claims.released(key.rsplit("/", 1)[-1])
