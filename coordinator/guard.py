"""The coordinator's handlers run under its lock: compiled with the kernel (``bus/native.py``),
so the wrapper around every plan the coordinator takes is no interpreted frame (issue 17)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

from etswarm.bus.clock import Waitable
from etswarm.coordinator.spec import RunFailed

_P = TypeVar("_P")  # what a handler is given: a payload, or a token's presence


def guard(
    lock: threading.Lock,
    finished: Waitable,
    handler: Callable[[str, _P], None],
    fail: Callable[[RunFailed], None],
) -> Callable[[str, _P], None]:
    """``handler`` run under ``lock``, not once ``finished`` is set; a RunFailed it raises goes
    to ``fail`` (which ends the run) instead of the bus thread."""

    def deliver(key: str, payload: _P) -> None:
        with lock:
            if finished.is_set():
                return
            try:
                handler(key, payload)
            except RunFailed as exc:
                fail(exc)

    return deliver
