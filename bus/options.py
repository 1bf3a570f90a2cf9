"""Command-line pieces every process shell shares: range-checked argument types, and the options
of a member joining a run (zenoh-python's example habit: an adder paired with a translator that
returns typed config). Pure argparse: the lean agent process imports it too."""

from __future__ import annotations

import argparse
import ipaddress
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple, TypeVar

MAX_SEED = 2**64 - 1
_T = TypeVar("_T")
MAX_WAIT_S = 1e6  # threading waits refuse timeouts past about 9e9 s; no wait needs days


def in_range(parse: Callable[[str], _T], ok: Callable[[_T], bool], want: str) -> Callable[[str], _T]:
    """An argparse type: ``parse`` the text and refuse it unless ``ok``, saying what is wanted."""

    def convert(text: str) -> _T:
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


# zenoh's locators: PROTO/ADDRESS[#METADATA]; an address is HOST:PORT, a unix socket's a path.
ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "vsock")
_ENDPOINT = re.compile(r"(?P<proto>[a-z][a-z0-9-]*)/(?P<address>[^#\s]+)(?P<meta>#[^\s]*)?")
_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")


def _host_problem(host: str) -> str | None:
    """Why ``host`` is neither an IP address nor a host name, or None."""
    bare = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        ipaddress.ip_address(bare)
        return None
    except ValueError:
        pass
    if bare != host:
        return f"{host} is not an IPv6 address"
    labels = host[:-1].split(".") if host.endswith(".") else host.split(".")
    if not host or len(host) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in labels):
        return f"{host!r} is not a host name or an IP address"
    if labels[-1].isdigit():
        return f"{host} is not an IP address (and a host name cannot end in a number)"
    return None


def endpoint_problem(text: str, listen: bool = False) -> str | None:
    """Why ``text`` is not a zenoh endpoint, or None: a known protocol, then HOST:PORT (an IP
    address, in brackets for IPv6, or a host name; a port from 1 to 65535, or 0 where
    ``listen``) or a unix socket's path."""
    match = _ENDPOINT.fullmatch(text)
    if match is None:
        return "not an endpoint (PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447)"
    proto, address = match["proto"], match["address"]
    if proto not in ENDPOINT_PROTOCOLS:
        return f"unknown protocol {proto!r} (one of {', '.join(ENDPOINT_PROTOCOLS)})"
    if proto in ("unixsock-stream", "vsock"):
        return None
    host, sep, port = address.rpartition(":")
    low = 0 if listen else 1
    if not sep:
        return "no port (PROTOCOL/HOST:PORT)"
    if not (port.isascii() and port.isdigit() and len(port) <= 5 and low <= int(port) <= 65535):
        return f"port {port!r} is not a number from {low} to 65535"
    return _host_problem(host)


def check_endpoint(option: str, text: str, listen: bool = False) -> str:
    """``text`` if it is an endpoint (:func:`endpoint_problem`), else a one-line ValueError naming
    ``option``. Parsed before any use: a bad port is refused here, not retried for ever by zenoh."""
    problem = endpoint_problem(text, listen)
    if problem is not None:
        raise ValueError(f"{option} {text!r}: {problem}")
    return text


def endpoint_type(option: str, listen: bool = False) -> Callable[[str], str]:
    """An argparse type (``option``'s, which argparse names): :func:`endpoint_problem`."""

    def convert(text: str) -> str:
        problem = endpoint_problem(text, listen)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
        return text

    return convert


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
        "--connect", required=True, type=endpoint_type("--connect"), metavar="ENDPOINT",
        help="the zenoh router, e.g. tcp/10.0.0.1:7447",
    )  # fmt: skip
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
