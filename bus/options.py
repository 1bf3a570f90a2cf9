"""Command-line pieces every process shell shares: range-checked argument types, and the options
of a member joining a run (zenoh-python's example habit: an adder paired with a translator that
returns typed config). Pure argparse: the lean agent process imports it too."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

MAX_SEED = 2**64 - 1
MAX_WAIT_S = 1e6  # threading waits refuse timeouts past about 9e9 s; no wait needs days


def in_range(parse: Callable[[str], Any], ok: Callable[[Any], bool], want: str) -> Callable[[str], Any]:
    """An argparse type: ``parse`` the text and refuse it unless ``ok``, saying what is wanted."""

    def convert(text: str) -> Any:
        try:
            value = parse(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        return value

    return convert


seed = in_range(int, lambda v: 0 <= v <= MAX_SEED, "an integer from 0 to 2^64 - 1")
wait_seconds = in_range(
    float, lambda v: 0 < v <= MAX_WAIT_S and math.isfinite(v), f"a number of seconds in (0, {MAX_WAIT_S:g}]"
)


def error_line(*parts: object) -> str:
    """``etswarm: error: ...`` as ONE line, whatever the parts held (a newline in a path, say)."""
    return "etswarm: error: " + " ".join(" ".join(str(p).split()) for p in parts)


class Member(NamedTuple):
    """How one member process joins a run: its run id, router, wait and credentials file."""

    run_id: str
    connect: str
    timeout: float
    credentials: Path | None


def add_member_options(p: argparse.ArgumentParser, default_timeout: float = 10.0) -> None:
    """The options of a member (agent, recorder) joining a run; :func:`member_of` reads them."""
    p.add_argument("--run-id", "--run", dest="run_id", required=True, metavar="RUN", help="the run to join")
    p.add_argument(
        "--connect", required=True, metavar="ENDPOINT", help="the zenoh router, e.g. tcp/10.0.0.1:7447"
    )
    p.add_argument(
        "--timeout", type=wait_seconds, default=default_timeout, metavar="S",
        help=f"longest wait for the router and the coordinator (default {default_timeout:g} s)",
    )  # fmt: skip
    p.add_argument(
        "--credentials", type=Path, metavar="FILE", help="this member's file of a secure run (MEMBER.json5)"
    )


def member_of(args: argparse.Namespace) -> Member:
    """The member options of ``args`` (:func:`add_member_options`)."""
    return Member(args.run_id, args.connect, args.timeout, args.credentials)
