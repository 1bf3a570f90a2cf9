"""What stands at a path the project is about to write a file at: every writer of every layer
(the CLI's outputs, the recorder's file, the credentials, the process logs) asks before it
writes anything, and refuses a path that holds a device, a named pipe, a socket, or a folder
where a file goes. Writing onto one would replace a device (a rename over ``/dev/null`` makes it
a regular file, as root), write into it (``/dev/full``), or block on a FIFO nobody reads.

A symbolic link is not refused: every writer replaces the link by its rename (or opens with
``O_NOFOLLOW``), never writing through it (docs/architecture.md, Output folders).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

_KINDS = (
    (stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISSOCK, "a socket"),
)  # fmt: skip


def not_a_file(path: Path | str) -> str | None:
    """What stands at ``path`` if it is neither nothing, a regular file nor a link (``"a
    character device"``, ...); None otherwise. The path's own entry is asked (lstat)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"a path that cannot be looked at ({exc.strerror or exc})"
    if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def refuse_unless_file(path: Path | str, what: str) -> None:
    """ValueError naming ``what`` (``--out X``) if ``path`` holds a device, a FIFO, a socket or a
    folder (:func:`not_a_file`): nothing is written there."""
    kind = not_a_file(path)
    if kind is not None:
        raise ValueError(f"{what}: is {kind}, not a regular file; nothing was written")
