"""Keep the Python thread state of zenoh's threads from one callback to the next.

zenoh runs each callback on a thread of its own runtime, and its binding makes and deletes a
thread state around every one of them: a fresh frame stack mapped and unmapped per message
(the why, and the figures, are at the top of ``bus/threadstate.c``). :func:`pin_thread`, called
first in every callback, keeps the thread's state for the thread's life. It comes with the
compiled kernel (``make native``); without it, a no-op: the same messages, more CPU for each.
"""

from __future__ import annotations

from collections.abc import Callable


def _unpinned() -> None:
    """Without the compiled kernel: each callback keeps paying for its thread state."""


def _pinner() -> Callable[[], None]:
    try:
        from etswarm.bus._threadstate import pin  # native/bus, only while the build is current
    except ImportError:
        return _unpinned
    return pin


pin_thread: Callable[[], None] = _pinner()
