"""The bounds on what a topology, an initial state or a recording may ask for.

A bad input must be refused in bounded time and memory, with one line naming the item and the
limit. The limits a user might need to raise are read from an environment variable when they are
checked (``ETSWARM_MAX_...``), each capped by a ceiling; the others are fixed:

* ``MAX_DEPTH`` (32): nesting of a YAML document, aliases expanded (a topology needs 6);
* ``MAX_DIMENSION`` (64): the state dimension d (the agents hold vectors as tuples);
* ``MAX_MAGNITUDE`` (1e40): every weight entry, leader input, initial state entry and protocol
  parameter. The largest quantity the law forms is the trigger term ``theta varpi ||e||^2``.
  With ``lam(|A|) <= d M`` for entries up to M, the paper gain is at most
  ``varpi <= n ((n + m) d M)^2 + n^2 (d M)^2 <= 5 n^3 d^2 M^2`` (m <= n inputs), and a state
  moves by at most the saturation level per unit time, so ``||e||^2 <= 4 d (M + M T)^2``.
  At the ceilings (n = 1e6, d = 64, T = 1e9) and M = 1e40 the product stays below 1e243, and
  the psi term ``varpi a T^3`` below 1e212: far from the float limit 1.8e308, so no square
  of the law overflows whatever the limits are raised to;
* ``MAX_DENSE_STATES`` (4096): n d for the dense eigen-decomposition that checks Assumption 1
  when semi-definite weights are needed to span the network (3.9 s and 130 MB at the limit);
* ``MAX_CHUNK_BYTES`` (256 MiB): one chunk of a recording, decompressed (the recorder writes
  64 KiB chunks; a chunk holds at least one whole message, and a summary may be large).

A recording is also bounded as a whole: ``RECORDING_BYTES`` (decompressed, checked against each
chunk's declared size before it is decompressed) and ``RECORDING_RECORDS`` (records read:
messages, and the channels, schemas and metadata around them). :func:`read_regular` reads a
small input file (credentials, fault plans) only if it is a regular file within its limit.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from etswarm.topology.errors import TopologyError

MAX_DEPTH = 32
MAX_DIMENSION = 64
MAX_MAGNITUDE = 1e40
MAX_DENSE_STATES = 4096
MAX_CHUNK_BYTES = 256 * 2**20


@dataclass(frozen=True)
class Limit:
    """A limit read from environment variable ``env`` (default ``default``, at most ``ceiling``)."""

    env: str
    default: float
    ceiling: float
    what: str

    def value(self) -> float:
        """The limit in force; a bad value of the variable is a one-line TopologyError."""
        raw = os.environ.get(self.env)
        if raw is None or raw.strip() == "":
            return self.default
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not 1 <= value <= self.ceiling:
            raise TopologyError(f"{self.env}={raw!r}: must be a number from 1 to {_num(self.ceiling)}")
        return value

    def hint(self) -> str:
        """How to raise it, for the end of a message."""
        return f"set {self.env} to raise it, up to {_num(self.ceiling)}"


def _num(x: float) -> str:
    return str(int(x)) if x == int(x) else f"{x:g}"


FILE_BYTES = Limit("ETSWARM_MAX_FILE_BYTES", 16 * 2**20, 2**32, "bytes of a topology or --x0 file")
VALUES = Limit("ETSWARM_MAX_VALUES", 1_000_000, 100_000_000, "values of a topology, aliases expanded")
AGENTS = Limit("ETSWARM_MAX_AGENTS", 10_000, 1_000_000, "agents")
HORIZON = Limit("ETSWARM_MAX_HORIZON", 1000.0, 1e9, "seconds of simulated time")
RECORDING_BYTES = Limit("ETSWARM_MAX_RECORDING_BYTES", 2**30, 2**40, "bytes of a recording, decompressed")
RECORDING_RECORDS = Limit("ETSWARM_MAX_MESSAGES", 1_000_000, 1e9, "messages (records) of a recording")
WALL_SECONDS = Limit("ETSWARM_MAX_WALL_SECONDS", 86_400.0, 1e6, "wall seconds of a real-time run")


def max_agents() -> int:
    return int(AGENTS.value())


def check_agents(label: str, n: int) -> None:
    """Refuse more than the agent limit (``n`` of 10^20 or more: "more than" it)."""
    limit = max_agents()
    if n > limit:
        count = f"{n}" if n < 10**20 else "more than 10^20"
        raise TopologyError(f"{label}: {count} agents, over the limit of {limit} ({AGENTS.hint()})")


def check_dimension(label: str, d: int) -> None:
    """Refuse a state dimension above MAX_DIMENSION."""
    if d > MAX_DIMENSION:
        raise TopologyError(f"{label}: dimension {d} is over the limit of {MAX_DIMENSION}")


def file_limit() -> int:
    return int(FILE_BYTES.value())


def check_file_size(label: str, size: int) -> None:
    """Refuse an input file of more than the file limit, before reading it."""
    limit = file_limit()
    if size > limit:
        raise TopologyError(
            f"{label}: {_mib(size)}, over the limit of {_mib(limit)} for an input file ({FILE_BYTES.hint()})"
        )


def _mib(size: int) -> str:
    return f"{size / 2**20:.1f} MiB" if size >= 2**20 else f"{size} bytes"


def size_text(size: int) -> str:
    """A size for a message: ``1 MiB``, ``1.5 GiB``, ``300 bytes``."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size} bytes"


class FileRefused(ValueError):
    """An input file that is not read: not a regular file, or over its size limit. The text
    (one line) says why, without the path: the caller names the file."""


_KINDS = (
    (stat.S_ISFIFO, "a named pipe, a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a directory"),
)


def not_regular(mode: int) -> str | None:
    """Why a file of this ``st_mode`` is not read (None for a regular file)."""
    for test, kind in _KINDS:
        if test(mode):
            return f"not a regular file ({kind})"
    return None if stat.S_ISREG(mode) else "not a regular file"


def read_regular(path: Path, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    Checked before reading and again on the open file: a named pipe is never opened for a
    blocking read (it would wait for a writer for ever) and a device like ``/dev/zero`` is
    never read, and the read stops one byte past the limit whatever the file does meanwhile.
    Raises :class:`FileRefused` (not regular, too large) or OSError (cannot be opened).
    """
    why = not_regular(os.stat(path).st_mode)
    if why is not None:
        raise FileRefused(why)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        why = not_regular(st.st_mode)  # replaced between the stat and the open
        if why is not None:
            raise FileRefused(why)
        if st.st_size > limit:
            raise FileRefused(f"larger than {size_text(limit)} ({size_text(st.st_size)})")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise FileRefused(f"larger than {size_text(limit)} (it grew while it was read)")
    return data


def magnitude_ok(value: float) -> bool:
    """True for a finite number of magnitude at most MAX_MAGNITUDE (NaN is not)."""
    return abs(value) <= MAX_MAGNITUDE
