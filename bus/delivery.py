"""What runs on zenoh's threads for every message a :class:`etswarm.bus.transport.ZenohBus` receives.

Compiled with the kernel (``bus/native.py``): one interpreted frame less per message in every
process, and the recorder's drain loop in C (issue 17). zenoh's objects are typed ``Any`` here:
the compiled code then checks nothing of them at run time, it only calls their methods.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from etswarm.bus.threadstate import pin_thread

Handler = Callable[[str, bytes], None]
Received = tuple[str, bytes, int]  # key, payload, receive time (ns since the epoch)


class Publishers:
    """A session's publishers by key, each declared (by ``declare``) on its key's first put:
    ``publish`` is one dict lookup and the put, no interpreted frame (every message sent)."""

    def __init__(self, declare: Callable[[str], Any]) -> None:
        self._declare = declare
        self._by_key: dict[str, Any] = {}
        self._lock = threading.Lock()  # two threads putting first on one key declare it once

    def publish(self, key: str, payload: bytes) -> None:
        pub = self._by_key.get(key)
        if pub is None:
            with self._lock:
                pub = self._by_key.get(key)
                if pub is None:
                    pub = self._by_key[key] = self._declare(key)
        pub.put(payload)

    def clear(self) -> None:
        self._by_key.clear()


def sample_callback(handler: Handler) -> Callable[[Any], None]:
    """The zenoh callback that hands ``handler`` each sample's key and payload."""

    def on_sample(sample: Any) -> None:
        pin_thread()  # zenoh's thread keeps its Python thread state (bus/threadstate.py)
        handler(str(sample.key_expr), sample.payload.to_bytes())

    return on_sample


def drain_fifo(subscriber: Any) -> list[Received]:
    """Everything queued on a FIFO subscriber so far, each with its receive time: the router's
    HLC stamp when it stamps, else now."""
    out: list[Received] = []
    while (sample := subscriber.try_recv()) is not None:
        stamp = sample.timestamp
        ns = int(stamp.get_time().timestamp() * 1e9) if stamp is not None else time.time_ns()
        out.append((str(sample.key_expr), sample.payload.to_bytes(), ns))
    return out
