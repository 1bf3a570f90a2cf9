"""The coordinator's handlers run under its lock: compiled with the kernel (``bus/native.py``),
so the wrapper around every plan the coordinator takes is no interpreted frame (issue 17)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from etswarm.bus.clock import Waitable
from etswarm.coordinator.spec import RunFailed

Handler = Callable[[str, Any], None]


def guard(
    lock: threading.Lock, finished: Waitable, handler: Handler, fail: Callable[[RunFailed], None]
) -> Handler:
    """``handler`` run under ``lock``, not once ``finished`` is set; a RunFailed it raises goes
    to ``fail`` (which ends the run) instead of the bus thread."""

    def deliver(key: str, payload: Any) -> None:
        with lock:
            if finished.is_set():
                return
            try:
                handler(key, payload)
            except RunFailed as exc:
                fail(exc)

    return deliver
