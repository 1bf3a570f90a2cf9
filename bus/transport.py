"""The single I/O seam (httpx's transport habit): every shell talks to a :class:`Bus`.

``ZenohBus`` is the real one; ``MemoryBus`` delivers in-process with the same semantics (tests
replace the network with it). Faults are not a bus: the receiver's inbox
(:mod:`etswarm.faults.inbox`) decides each copy's fate after the bus delivered it. Handlers run on the
bus's threads: they must be short (the shells take their own lock and never block there).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

from etswarm.bus.delivery import Handler, Publishers, Received, drain_fifo, sample_callback
from etswarm.bus.keys import key_matches
from etswarm.bus.threadstate import pin_thread

if TYPE_CHECKING:
    import zenoh

Drain = Callable[[], list[Received]]
TokenHandler = Callable[[str, bool], None]
QueryHandler = Callable[[str], tuple[bool, bytes]]


class Bus(Protocol):
    """What the agent, coordinator and recorder shells need from a network."""

    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` on ``key``, reliably and blocking under congestion."""

    def subscribe(self, pattern: str, handler: Handler) -> None:
        """Call ``handler(key, payload)`` for every message on a key matching ``pattern``."""

    def subscribe_drain(self, pattern: str) -> Drain:
        """Queue messages on ``pattern`` without a callback each; the returned function takes
        everything queued so far (for consumers that work in batches, like the recorder)."""

    def serve(self, pattern: str, handler: QueryHandler) -> None:
        """Answer queries on ``pattern``: ``handler(key) -> (ok, payload)``."""

    def query(self, key: str, timeout: float) -> tuple[bool, bytes] | None:
        """Ask ``key``; ``(ok, payload)`` of the first reply, or None if none in time."""

    def declare_token(self, key: str) -> None:
        """Declare a liveliness token that lives as long as this bus."""

    def watch_tokens(self, pattern: str, handler: TokenHandler) -> None:
        """``handler(key, alive)`` for tokens matching ``pattern`` (present ones included)."""

    def live_tokens(self, pattern: str, timeout: float) -> list[str]:
        """The keys of the tokens matching ``pattern`` alive now (waiting at most ``timeout``)."""

    def close(self) -> None:
        """Release everything (for zenoh: close the session)."""


ASK_FIRST_S = 1.0  # how long the first try of ask() waits for a reply; each next one twice as long
ASK_LONGEST_S = 8.0


def ask(bus: Bus, key: str, timeout: float) -> tuple[bool, bytes] | None:
    """Query ``key`` until somebody answers or ``timeout`` passes: (ok, payload), or None.

    A queryable that is not declared yet (its process still starting) answers nothing, so an
    empty answer is retried; an error reply is an answer. Each try waits twice as long as the
    last (1 s, 2 s, ... up to 8 s): a coordinator slow to answer a thousand agents joining at
    once is not asked again before it could answer (a reply after its query's timeout is lost).
    """
    deadline = time.monotonic() + timeout
    wait = ASK_FIRST_S
    while (left := deadline - time.monotonic()) > 0:
        reply = bus.query(key, timeout=min(wait, max(left, 0.05)))
        if reply is not None:
            return reply
        wait = min(2 * wait, ASK_LONGEST_S)
        time.sleep(min(0.1, max(deadline - time.monotonic(), 0.0)))
    return None


class MemoryBus:
    """An in-process broker: one per 'network', with a view per node (``node()``).

    Like a network, it delivers on a thread of its own, in publication order: a handler that
    publishes never re-enters another handler on its own stack (nodes handle messages under
    their own locks, exactly as they do on zenoh's delivery threads).
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._subs: list[tuple[str, Handler]] = []
        self._queryables: list[tuple[str, QueryHandler]] = []
        self._tokens: set[str] = set()
        self._token_watchers: list[tuple[str, TokenHandler]] = []
        self._queue: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        threading.Thread(target=self._dispatch, name="memory-bus", daemon=True).start()

    def _dispatch(self) -> None:
        while True:
            self._queue.get()()

    def node(self) -> MemoryNode:
        return MemoryNode(self)

    def _publish(self, key: str, payload: bytes) -> None:
        with self._lock:
            subs = [h for p, h in self._subs if key_matches(p, key)]
        for h in subs:
            self._queue.put(lambda h=h: h(key, payload))  # type: ignore[misc]

    def _query(self, key: str, timeout: float) -> tuple[bool, bytes] | None:
        """The first matching queryable's answer, or None if none answers within ``timeout``
        (it runs on a thread of its own, as a remote queryable would: a slow one never blocks
        the asker past its timeout)."""
        with self._lock:
            handlers = [h for p, h in self._queryables if key_matches(p, key)]
        if not handlers:
            return None
        answer: list[tuple[bool, bytes]] = []
        done = threading.Event()

        def serve() -> None:
            answer.append(handlers[0](key))
            done.set()

        threading.Thread(target=serve, name="memory-query", daemon=True).start()
        return answer[0] if done.wait(timeout) else None

    def _forget(self, handlers: set[int]) -> None:
        """Drop the subscriptions, queryables and token watchers whose handlers are ``handlers``."""
        with self._lock:
            self._subs = [(p, h) for p, h in self._subs if id(h) not in handlers]
            self._queryables = [(p, h) for p, h in self._queryables if id(h) not in handlers]
            self._token_watchers = [(p, h) for p, h in self._token_watchers if id(h) not in handlers]

    def _set_token(self, key: str, alive: bool) -> None:
        with self._lock:
            (self._tokens.add if alive else self._tokens.discard)(key)
            watchers = [h for p, h in self._token_watchers if key_matches(p, key)]
        for h in watchers:
            self._queue.put(lambda h=h: h(key, alive))  # type: ignore[misc]


class MemoryNode:
    """One node's view of a :class:`MemoryBus` (its tokens vanish when it closes)."""

    def __init__(self, broker: MemoryBus) -> None:
        self._broker = broker
        self._own_tokens: list[str] = []
        self._own_handlers: set[int] = set()  # ids of what this node declared, forgotten on close
        self._keep: list[object] = []  # the handlers themselves, so that their ids stay unique
        self._closed = False

    def _own(self, handler: object) -> None:
        self._keep.append(handler)
        self._own_handlers.add(id(handler))

    def publish(self, key: str, payload: bytes) -> None:
        if not self._closed:
            self._broker._publish(key, payload)

    def subscribe(self, pattern: str, handler: Handler) -> None:
        # a wrapper per subscription: one handler subscribed twice is two subscriptions
        def deliver(key: str, payload: bytes) -> None:
            handler(key, payload)

        self._own(deliver)
        with self._broker._lock:
            self._broker._subs.append((pattern, deliver))

    def subscribe_drain(self, pattern: str) -> Drain:
        pending: queue.SimpleQueue[Received] = queue.SimpleQueue()
        self.subscribe(pattern, lambda k, p: pending.put((k, p, time.time_ns())))

        def drain() -> list[Received]:
            out = []
            while not pending.empty():
                out.append(pending.get())
            return out

        return drain

    def serve(self, pattern: str, handler: QueryHandler) -> None:
        def answer(key: str) -> tuple[bool, bytes]:
            return handler(key)

        self._own(answer)
        with self._broker._lock:
            self._broker._queryables.append((pattern, answer))

    def query(self, key: str, timeout: float) -> tuple[bool, bytes] | None:
        return self._broker._query(key, timeout)

    def declare_token(self, key: str) -> None:
        self._own_tokens.append(key)
        self._broker._set_token(key, True)

    def watch_tokens(self, pattern: str, handler: TokenHandler) -> None:
        self._own(handler)
        with self._broker._lock:
            self._broker._token_watchers.append((pattern, handler))
            present = [k for k in self._broker._tokens if key_matches(pattern, k)]
        for k in present:
            self._broker._queue.put(lambda k=k: handler(k, True))  # type: ignore[misc]

    def live_tokens(self, pattern: str, timeout: float) -> list[str]:
        with self._broker._lock:
            return sorted(k for k in self._broker._tokens if key_matches(pattern, k))

    def close(self) -> None:
        """Release everything, as a closed zenoh session does: its subscriptions, queryables,
        watchers and tokens (the tokens' watchers hear them go, once)."""
        if self._closed:
            return
        self._closed = True
        self._broker._forget(self._own_handlers)
        for k in self._own_tokens:
            self._broker._set_token(k, False)
        self._own_tokens.clear()


class ZenohBus:
    """A :class:`Bus` over a zenoh session (opened by :func:`etswarm.bus.session.open_session`)."""

    def __init__(self, session: zenoh.Session) -> None:
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self._publishers = Publishers(self._declare_publisher)
        # ``publish`` is the compiled one itself: no frame of this class per message sent
        self.publish: Callable[[str, bytes], None] = self._publishers.publish
        self._keep: list[object] = []  # declared entities live as long as the bus
        self.close_error: str | None = None

    def _declare_publisher(self, key: str) -> zenoh.Publisher:
        z = self._zenoh
        return self.session.declare_publisher(
            key,
            congestion_control=z.CongestionControl.BLOCK,
            reliability=z.Reliability.RELIABLE,
            # not express: under load the router then packs the messages queued for one link
            # into one batch. Express gave each its own batch, so a link's few batch slots
            # filled and BLOCK stalled the router's forwarding for every link: real time
            # random-200 delay p50 150-270 ms with it, 18-21 ms without; the same sporadic
            # latency and virtual-clock CPU either way (issue 17).
            express=False,
        )

    def subscribe(self, pattern: str, handler: Handler) -> None:
        # indirect=False: run the handler on zenoh's receiving thread. The default hands every
        # sample to a separate Python thread, one more wake-up on each hop of a step.
        callback = self._zenoh.handlers.Callback(sample_callback(handler), indirect=False)
        self._keep.append(self.session.declare_subscriber(pattern, callback))

    def subscribe_drain(self, pattern: str) -> Drain:
        # A Rust-side FIFO: no Python callback (and no GIL hand-over) per message.
        sub = self.session.declare_subscriber(pattern, self._zenoh.handlers.FifoChannel(1 << 20))
        self._keep.append(sub)

        return lambda: drain_fifo(sub)

    def serve(self, pattern: str, handler: QueryHandler) -> None:
        def on_query(query: zenoh.Query) -> None:
            pin_thread()
            ok, payload = handler(str(query.key_expr))
            if ok:
                query.reply(query.key_expr, payload)
            else:
                query.reply_err(payload)

        self._keep.append(self.session.declare_queryable(pattern, on_query))

    def query(self, key: str, timeout: float) -> tuple[bool, bytes] | None:
        for reply in self.session.get(key, timeout=timeout):
            if reply.ok is not None:
                return True, reply.ok.payload.to_bytes()
            err = reply.err
            if err is None:
                continue  # neither ok nor an error: nothing to read
            payload = err.payload.to_bytes()
            if payload == b"Timeout":  # zenoh's own error reply when nobody answered in time
                return None
            return False, payload
        return None

    def declare_token(self, key: str) -> None:
        self._keep.append(self.session.liveliness().declare_token(key))

    def watch_tokens(self, pattern: str, handler: TokenHandler) -> None:
        z = self._zenoh

        def on_sample(sample: zenoh.Sample) -> None:
            pin_thread()
            handler(str(sample.key_expr), sample.kind == z.SampleKind.PUT)

        self._keep.append(self.session.liveliness().declare_subscriber(pattern, on_sample, history=True))

    def live_tokens(self, pattern: str, timeout: float) -> list[str]:
        found = []
        for reply in self.session.liveliness().get(pattern, timeout=timeout):
            if reply.ok is not None:
                found.append(str(reply.ok.key_expr))
        return sorted(found)

    def close(self) -> None:
        """Close the session; zenoh's own error (``close operation timed out!`` when the router is
        gone or stopped: zenoh bounds the close itself) is absorbed and kept in ``close_error``."""
        self._keep.clear()
        self._publishers.clear()
        try:
            self.session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() untyped
        except Exception as exc:  # zenoh.ZError: the process is leaving anyway; say why, not a traceback
            self.close_error = str(exc).split(" at ", 1)[0]
