"""The Bus contract (bus/transport.py) the shells rely on, one suite over both implementations.

Each test runs on a MemoryBus's nodes (layer ``threads``) and on ZenohBus client sessions of a
zenoh router on a fresh loopback port (layer ``processes``): the layer marks are the
``network`` fixture's parameters'. Every wait is a poll with a deadline; a subscription is
"wired" (its declaration has reached the publisher) once a probe published on it has arrived.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import pytest

from etswarm.bus.transport import Bus, MemoryBus, Received, ask
from tests.helpers import wait_until

PROBE = b"probe"
WAIT_S = 5.0  # deadline of every wait for something the network is due to deliver


class Network:
    """Buses joined to one network; the fixture closes every one still open."""

    def __init__(self, kind: str, make: Callable[[], Bus]) -> None:
        self.kind = kind
        self._make = make
        self._open: list[Bus] = []

    def bus(self) -> Bus:
        bus = self._make()
        self._open.append(bus)
        return bus

    def close(self, bus: Bus) -> None:
        self._open.remove(bus)
        bus.close()

    def close_all(self) -> None:
        while self._open:
            self.close(self._open[-1])


@pytest.fixture(
    params=[
        pytest.param("memory", marks=pytest.mark.threads),
        pytest.param("zenoh", marks=pytest.mark.processes),
    ]
)
def network(request: pytest.FixtureRequest) -> Iterator[Network]:
    if request.param == "memory":
        broker = MemoryBus()
        net = Network("memory", broker.node)
        try:
            yield net
        finally:
            net.close_all()
        return
    from etswarm.bus.session import connect_bus, open_session

    endpoint: str = request.getfixturevalue("endpoint")
    router = open_session("router", listen=[endpoint])
    try:
        net = Network("zenoh", lambda: connect_bus(endpoint, WAIT_S))
        try:
            yield net
        finally:
            net.close_all()
    finally:
        router.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() untyped


class Heard:
    """A subscriber's handler: what it was given, in order (probes apart)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._got: list[tuple[str, bytes]] = []

    def __call__(self, key: str, payload: bytes) -> None:
        with self._lock:
            self._got.append((key, payload))

    def probed(self) -> bool:
        with self._lock:
            return any(p == PROBE for _, p in self._got)

    def messages(self) -> list[tuple[str, bytes]]:
        with self._lock:
            return [(k, p) for k, p in self._got if p != PROBE]


def wire(publisher: Bus, key: str, *heard: Heard) -> None:
    """Publish probes on ``key`` until each of ``heard`` has one."""
    deadline = time.monotonic() + WAIT_S
    while not all(h.probed() for h in heard):
        assert time.monotonic() < deadline, f"no probe on {key} arrived within {WAIT_S} s"
        publisher.publish(key, PROBE)
        time.sleep(0.02)


def test_publish_reaches_the_matching_patterns_only(network: Network) -> None:
    """``*`` is one chunk, ``**`` any number, a plain key itself; other keys reach nobody."""
    a, b = network.bus(), network.bus()
    one, deep, exact, other = Heard(), Heard(), Heard(), Heard()
    a.subscribe("c/x/*", one)
    a.subscribe("c/**", deep)
    a.subscribe("c/y/z", exact)
    a.subscribe("d/*", other)
    wire(b, "c/x/p", one, deep)
    wire(b, "c/y/z", exact)
    wire(b, "d/p", other)
    sent = [("c/x/1", b"1"), ("c/x/1/deeper", b"2"), ("c/y/z", b"3"), ("d/x/1", b"4"), ("c/x/2", b"5"),
            ("c/y", b"6"), ("e/x/1", b"7"), ("c/end", b"8")]  # fmt: skip
    for key, payload in sent:
        b.publish(key, payload)
    # One bus hands its subscribers each message in turn: once the last has reached `deep`,
    # every earlier one has reached whoever it was due to.
    wait_until(lambda: ("c/end", b"8") in deep.messages(), WAIT_S, "the last message")
    assert one.messages() == [("c/x/1", b"1"), ("c/x/2", b"5")]
    assert deep.messages() == [m for m in sent if m[0].startswith("c/")]
    assert exact.messages() == [("c/y/z", b"3")]
    assert other.messages() == []


def test_one_publishers_messages_arrive_in_order(network: Network) -> None:
    """Messages of one bus, on one key or several, arrive in the order they were published."""
    a, b = network.bus(), network.bus()
    heard = Heard()
    a.subscribe("o/*", heard)
    wire(b, "o/p", heard)
    sent = [(f"o/{k % 3}", str(k).encode()) for k in range(300)]
    for key, payload in sent:
        b.publish(key, payload)
    wait_until(lambda: len(heard.messages()) >= len(sent), WAIT_S, f"{len(sent)} messages")
    assert heard.messages() == sent


def test_subscribe_drain_returns_what_is_queued_then_nothing(network: Network) -> None:
    """A drain gives every queued message on its pattern once, in order, with its receive time."""
    a, b = network.bus(), network.bus()
    drain = a.subscribe_drain("q/*")
    assert drain() == []
    got: list[Received] = []
    deadline = time.monotonic() + WAIT_S
    while not any(p == PROBE for _, p, _ in got):  # wired
        assert time.monotonic() < deadline, "no probe drained"
        b.publish("q/p", PROBE)
        time.sleep(0.02)
        got += drain()
    sent = [("q/1", b"1"), ("x/1", b"no"), ("q/1/x", b"no"), ("q/2", b"2"), ("q/3", b"3")]
    before = time.time_ns()
    for key, payload in sent:
        b.publish(key, payload)

    def data() -> list[Received]:
        return [m for m in got if m[1] != PROBE]

    deadline = time.monotonic() + WAIT_S
    while len(data()) < 3:
        assert time.monotonic() < deadline, f"drained only {data()}"
        time.sleep(0.01)
        got += drain()
    assert [(k, p) for k, p, _ in data()] == [("q/1", b"1"), ("q/2", b"2"), ("q/3", b"3")]
    assert all(abs(ns - before) < 60 * 10**9 for _, _, ns in data())  # ns since the epoch
    assert drain() == []


def test_a_served_key_answers_and_an_unserved_one_is_none_within_the_timeout(network: Network) -> None:
    """``serve`` answers ``query`` with ``(ok, payload)`` (an error reply too); a key nobody
    serves gives None, in no more than its timeout."""
    a, b = network.bus(), network.bus()
    asked: list[str] = []

    def answer(key: str) -> tuple[bool, bytes]:
        asked.append(key)
        return (True, b"yes " + key.encode()) if key == "s/ok" else (False, b"no " + key.encode())

    b.serve("s/*", answer)
    assert ask(a, "s/ok", WAIT_S) == (True, b"yes s/ok")  # served once its declaration is in
    assert a.query("s/ok", WAIT_S) == (True, b"yes s/ok")
    assert a.query("s/bad", WAIT_S) == (False, b"no s/bad")
    assert set(asked) == {"s/ok", "s/bad"}
    for key in ("nobody/x", "s/ok/deeper"):
        started = time.monotonic()
        assert a.query(key, 0.5) is None
        assert time.monotonic() - started < 0.5 + 1.0


def test_a_query_answered_too_late_is_none(network: Network) -> None:
    """A queryable slower than the timeout gives None ("none in time"), not its late answer."""
    a, b = network.bus(), network.bus()
    release = threading.Event()

    def slow(key: str) -> tuple[bool, bytes]:
        if key == "slow/wait":
            release.wait(2.0)
        return True, b"late"

    b.serve("slow/*", slow)
    assert ask(a, "slow/now", WAIT_S) == (True, b"late")
    try:
        started = time.monotonic()
        reply = a.query("slow/wait", 0.3)
        elapsed = time.monotonic() - started
    finally:
        release.set()
    assert reply is None and elapsed < 0.3 + 1.2  # not the 2 s the answer takes


def test_ask_retries_until_a_late_queryable_answers(network: Network) -> None:
    """``ask`` before anybody serves: it keeps asking, and returns the answer once one is served."""
    a, b = network.bus(), network.bus()
    replies: list[tuple[bool, bytes] | None] = []
    asking = threading.Thread(target=lambda: replies.append(ask(a, "late/x", WAIT_S)), daemon=True)
    asking.start()
    time.sleep(0.3)  # a few unanswered tries
    assert asking.is_alive()
    b.serve("late/*", lambda key: (True, b"here " + key.encode()))
    asking.join(WAIT_S + 1.0)
    assert replies == [(True, b"here late/x")]
    started = time.monotonic()
    assert ask(a, "never/x", 0.5) is None
    assert 0.5 <= time.monotonic() - started < 0.5 + 1.5


def test_tokens_are_reported_present_new_and_gone_and_listed_while_alive(network: Network) -> None:
    """``watch_tokens`` reports the tokens already there, then new ones, then one whose bus
    closed; ``live_tokens`` lists the live ones; tokens off the pattern are never reported."""
    a, b, c = network.bus(), network.bus(), network.bus()
    events = Heard()
    b.declare_token("tok/b")
    b.declare_token("elsewhere/b")

    def seen() -> list[tuple[str, bool]]:
        return [(k, p == b"1") for k, p in events.messages()]

    a.watch_tokens("tok/*", lambda key, alive: events(key, b"1" if alive else b"0"))
    wait_until(lambda: ("tok/b", True) in seen(), WAIT_S, "the token already there")
    c.declare_token("tok/c")
    wait_until(lambda: ("tok/c", True) in seen(), WAIT_S, "the new token")
    wait_until(lambda: a.live_tokens("tok/*", 1.0) == ["tok/b", "tok/c"], WAIT_S, "both tokens listed")
    network.close(c)
    wait_until(lambda: ("tok/c", False) in seen(), WAIT_S, "the closed bus's token to go")
    wait_until(lambda: a.live_tokens("tok/*", 1.0) == ["tok/b"], WAIT_S, "the token left listed")
    assert seen() == [("tok/b", True), ("tok/c", True), ("tok/c", False)]
    assert a.live_tokens("elsewhere/*", 1.0) == ["elsewhere/b"]


def test_a_closed_bus_hears_and_answers_nothing_more(network: Network) -> None:
    """``close`` releases everything: the bus's subscriptions and queryables are gone."""
    a, b, c = network.bus(), network.bus(), network.bus()
    closing, staying = Heard(), Heard()
    b.subscribe("r/*", closing)
    c.subscribe("r/*", staying)
    b.serve("r/q", lambda key: (True, b"b"))
    wire(a, "r/p", closing, staying)
    assert ask(a, "r/q", WAIT_S) == (True, b"b")
    network.close(b)
    a.publish("r/1", b"after")
    wait_until(lambda: staying.messages() == [("r/1", b"after")], WAIT_S, "the bus still open to hear it")
    time.sleep(0.2)  # the closed one would have heard it by now, as the open one did
    assert closing.messages() == []
    assert a.query("r/q", 0.5) is None
