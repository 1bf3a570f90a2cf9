"""Which agents `etswarm agents --ids SPEC` starts: lists, ranges in topology order, shards."""

from __future__ import annotations

import pytest

from etswarm.coordinator.group import SelectionError, select_ids

pytestmark = pytest.mark.pure

AGENTS = [str(k) for k in range(1, 11)] + ["a", "b"]  # topology order, ids as strings


def test_a_list_and_ranges_select_in_topology_order() -> None:
    """Items are ids or A..B ranges (both ends included), returned in topology order."""
    assert select_ids("4..6, 1", AGENTS) == ["1", "4", "5", "6"]
    assert select_ids("10..b", AGENTS) == ["10", "a", "b"]
    assert select_ids("b", AGENTS) == ["b"]


@pytest.mark.parametrize("m", [1, 2, 3, 5, 12])
def test_shards_cover_every_agent_once_in_contiguous_blocks_of_nearly_equal_size(m: int) -> None:
    """k/m for k = 1..m: a partition of the agents, in order, sizes differing by at most one."""
    shards = [select_ids(f"{k}/{m}", AGENTS) for k in range(1, m + 1)]
    assert [a for s in shards for a in s] == AGENTS
    sizes = [len(s) for s in shards]
    assert max(sizes) - min(sizes) <= 1 and min(sizes) >= 1


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("11", "unknown agent '11'"),
        ("1..z", "unknown agent 'z' in range '1..z'"),
        ("6..4", "runs backwards"),
        ("1,1", "agent '1' is named twice"),
        ("1..3,2", "agent '2' is named twice"),
        ("1,,2", "an empty item"),
        ("0/3", "1 <= k <= m"),
        ("4/3", "1 <= k <= m"),
        ("x/3", "integers"),
        ("1/13", "13 shards of 12 agents"),
    ],
)
def test_a_spec_that_selects_no_agent_of_the_run_is_a_one_line_error(spec: str, needle: str) -> None:
    """Each bad spec names itself and what is wrong, on one line."""
    with pytest.raises(SelectionError) as err:
        select_ids(spec, AGENTS)
    text = str(err.value)
    assert needle in text and f"--ids {spec!r}" in text and "\n" not in text
