"""zenoh's callback threads keep their Python thread state from one message to the next.

A ``threading.local`` lives in the thread state, so it survives from one callback to the next
only if the thread state does: that is what ``etswarm.bus.threadstate.pin_thread`` is for (the why and
the figures are at the top of ``bus/threadstate.c``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import etswarm.bus.delivery
from etswarm.bus import native
from etswarm.bus.session import connect_bus, open_session
from etswarm.bus.threadstate import _unpinned

pytestmark = [
    pytest.mark.processes,
    pytest.mark.skipif(native.status() != "compiled", reason="the pin comes with the compiled kernel"),
]
MESSAGES = 40
WAIT_S = 5.0
ROOT = Path(__file__).resolve().parents[1]


class Callbacks:
    """Each callback notes whether its thread's ``threading.local`` still held the last mark."""

    def __init__(self) -> None:
        self.local = threading.local()
        self.kept: list[bool] = []
        self.arrived = threading.Event()

    def __call__(self, key: str, payload: bytes) -> None:
        me = threading.get_native_id()
        self.kept.append(getattr(self.local, "thread", None) == me)
        self.local.thread = me
        self.arrived.set()


def kept_states(endpoint: str, pin: bool) -> list[bool]:
    """In this process: a router, a publisher and a subscriber; MESSAGES sent one at a time,
    each awaited; for each callback, whether its thread's local still held the last mark."""
    if not pin:
        etswarm.bus.delivery.pin_thread = _unpinned  # this process only: a pinned thread stays pinned
    router = open_session("router", listen=[endpoint])
    publisher, subscriber = connect_bus(endpoint, WAIT_S), connect_bus(endpoint, WAIT_S)
    try:
        heard = Callbacks()
        subscriber.subscribe("pin/test", heard)
        deadline = time.monotonic() + WAIT_S
        while not heard.arrived.wait(0.02):  # until the subscription has reached the publisher
            assert time.monotonic() < deadline, "the subscription was not wired"
            publisher.publish("pin/test", b"probe")
        heard.kept.clear()
        for _ in range(MESSAGES):
            heard.arrived.clear()
            publisher.publish("pin/test", b"x")
            assert heard.arrived.wait(WAIT_S), "a message was lost"
        return heard.kept
    finally:
        publisher.close()
        subscriber.close()
        router.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() untyped


def _in_a_fresh_process(endpoint: str, pin: bool) -> list[bool]:
    """:func:`kept_states` in a process of its own: zenoh's threads are the process's, and one
    that an earlier test pinned stays pinned."""
    code = f"import json, tests.test_threadstate as t; print(json.dumps(t.kept_states({endpoint!r}, {pin})))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    kept: list[bool] = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(kept) == MESSAGES
    return kept


def test_a_callback_thread_keeps_its_thread_state(endpoint: str) -> None:
    """With the pin, a zenoh thread's threading.local survives from each callback to the next."""
    kept = _in_a_fresh_process(endpoint, pin=True)
    assert kept.count(False) <= 4  # a thread's first callback, on each of zenoh's few threads


def test_without_the_pin_every_callback_starts_a_new_thread_state(endpoint: str) -> None:
    """The control: unpinned, zenoh's binding makes a new thread state for every callback."""
    assert not any(_in_a_fresh_process(endpoint, pin=False))
