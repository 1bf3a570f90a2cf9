"""Agent ids handed out to processes that do not know theirs (coordinator/claims.py)."""

from __future__ import annotations

import pytest

from etswarm.coordinator.claims import Claims

pytestmark = pytest.mark.pure


def test_claims_hand_out_every_agent_once_in_topology_order_then_none() -> None:
    """Fresh claims go in topology order, each id once, and None when every agent is taken."""
    claims = Claims(["b", "a", "c"], lease=30.0)
    assert [claims.claim(0.0) for _ in range(4)] == ["b", "a", "c", None]


def test_a_joined_agent_is_never_handed_out_and_a_silent_claim_lapses_after_its_lease() -> None:
    """An agent started with its id (joined) is skipped; a claimer that never joins gives its
    id back after the lease, and only then."""
    claims = Claims(["1", "2", "3"], lease=10.0)
    claims.joined("2")
    assert claims.claim(0.0) == "1"
    assert claims.claim(1.0) == "3"
    assert claims.claim(9.9) is None  # "1" and "3" still within their lease
    claims.joined("3")
    assert claims.claim(10.0) == "1"  # "1" never joined: handed out again
    assert claims.claim(10.0) is None


def test_a_claim_held_by_a_live_claimer_never_lapses_and_is_freed_when_it_goes() -> None:
    """Rule 2: held while its claimer lives (past any lease), free at once when it goes unjoined."""
    claims = Claims(["1", "2", "3"], lease=10.0)
    assert claims.claim(0.0, "p1") == "1"
    assert claims.claim(100.0, "p2") == "2"  # "1" is still held by p1, long past the lease
    claims.joined("2")
    assert claims.released("p2") == []  # it joined: nothing to give back
    assert claims.released("p1") == ["1"]
    assert claims.claim(100.0, "p3") == "1"


def test_a_rogue_claimer_is_named_with_the_ids_it_holds() -> None:
    """Rule 5: one session claiming every id and joining none is named in one clause."""
    claims = Claims(["1", "2", "3", "4", "5"], lease=30.0)
    for _ in range(5):
        claims.claim(0.0, "rogue-77")
    assert claims.claim(0.0, "honest") is None
    assert claims.unjoined() == "; ids 1..5 claimed by one session (claimer rogue-77) and never joined"
    claims.joined("3")
    assert claims.unjoined() == "; ids 1, 2, 4, 5 claimed by one session (claimer rogue-77) and never joined"
