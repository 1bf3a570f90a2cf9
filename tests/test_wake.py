"""``etswarm.bus.clock.Wake``: the real-time driver's event on a raw lock keeps ``threading.Event``'s
semantics."""

from __future__ import annotations

import threading
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from etswarm.bus.clock import ManualClock, SystemClock, Wake

pytestmark = pytest.mark.threads


def test_a_new_wake_is_not_set_and_a_wait_times_out() -> None:
    """Not set at first: a bounded wait returns False after its timeout."""
    wake = Wake()
    started = time.monotonic()
    assert not wake.is_set()
    assert wake.wait(0.05) is False
    assert time.monotonic() - started >= 0.04


def test_set_stays_set_through_waits_until_cleared() -> None:
    """A wait on a set wake returns True at once and leaves it set; clear unsets it."""
    wake = Wake()
    wake.set()
    assert wake.wait(5.0) is True
    assert wake.wait(5.0) is True and wake.is_set()
    wake.clear()
    assert not wake.is_set() and wake.wait(0.0) is False


@given(st.lists(st.sampled_from(["set", "clear", "wait"]), max_size=30))
def test_any_sequence_of_calls_matches_threading_event(calls: list[str]) -> None:
    """Set twice, clear twice, wait on either: the same answers as a threading.Event."""
    wake, event = Wake(), threading.Event()
    for call in calls:
        if call == "wait":
            assert wake.wait(0.0) == event.wait(0.0)
        else:
            getattr(wake, call)()
            getattr(event, call)()
        assert wake.is_set() == event.is_set()


def test_a_set_from_another_thread_ends_a_long_wait() -> None:
    """The driver's case: a handler's set wakes the waiting thread well before its timeout."""
    wake = Wake()
    woke: list[tuple[bool, float]] = []

    def waiter() -> None:
        started = time.monotonic()
        woke.append((wake.wait(30.0), time.monotonic() - started))

    thread = threading.Thread(target=waiter)
    thread.start()
    time.sleep(0.05)
    wake.set()
    thread.join(10)
    assert woke and woke[0][0] is True and woke[0][1] < 10


@pytest.mark.parametrize("clock", [SystemClock(), ManualClock()])
def test_both_clocks_wait_on_a_wake(clock: SystemClock | ManualClock) -> None:
    """A clock's wait takes a Wake as it takes an Event: True once set, False on timeout."""
    wake = Wake()
    assert clock.wait(wake, 0.01) is False
    wake.set()
    assert clock.wait(wake, 0.01) is True
