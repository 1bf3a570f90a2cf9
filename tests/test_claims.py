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
