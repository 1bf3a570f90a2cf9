"""Checks of command-line values that go into files, certificates and endpoints: each refuses
with one line naming the value (a :class:`etswarm.cli.options.UsageError`)."""

from __future__ import annotations

import ipaddress
import re
import socket
from pathlib import Path

from etswarm.cli.options import UsageError

MAX_HOST = 253  # a DNS name, dots included
_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")  # each used with fullmatch
_PORT_ZERO = re.compile(r"(?P<proto>[a-z]+)/(?P<host>.*):0(?P<rest>#.*)?")


def _shown(value: str, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + "...'"


def check_router_host(host: str) -> str:
    """A host name or an IP address the members reach the router by (its certificate's
    subject alternative names): an IPv4 or IPv6 address, or a DNS name of letters, digits and
    hyphens in dot-separated labels of 1 to 63, whose last label is not all digits."""
    where = f"--router-host {_shown(host)}"
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    if not host:
        raise UsageError(f"{where}: empty (give a host name or an IP address)")
    if len(host) > MAX_HOST:
        raise UsageError(f"{where}: {len(host)} characters, over the limit of {MAX_HOST} for a host name")
    labels = host[:-1].split(".") if host.endswith(".") else host.split(".")
    if not all(_LABEL.fullmatch(label) for label in labels):
        raise UsageError(
            f"{where}: not a host name or an IP address (a name is labels of letters, digits and "
            "hyphens, joined by dots)"
        )
    if labels[-1].isdigit():
        raise UsageError(f"{where}: not an IP address (and a host name cannot end in a number)")
    return host


def linked_hosts(count: int, values: list[str] | None) -> list[list[str]]:
    """Each linked router's hosts (``--routers K``), from ``--router-host N=HOST`` (repeatable);
    a router given none is named by 127.0.0.1 and localhost, as a single router is."""
    hosts: list[list[str]] = [[] for _ in range(count)]
    for value in values or []:
        n, sep, host = value.partition("=")
        if not sep:
            raise UsageError(
                f"--router-host {_shown(value)}: with --routers, say which router it names: N=HOST "
                f"(N from 1 to {count})"
            )
        if not (n.isascii() and n.isdigit() and 1 <= int(n) <= count):
            raise UsageError(f"--router-host {_shown(value)}: no router {_shown(n)} of --routers {count}")
        name = check_router_host(host)
        hosts[int(n) - 1] += [] if name in hosts[int(n) - 1] else [name]
    return [h or ["127.0.0.1", "localhost"] for h in hosts]


def check_mount(mount: Path | None) -> Path | None:
    """``--mount DIR``: where the members find the files, written into them: an absolute path."""
    if mount is None:
        return None
    text = str(mount)
    if not mount.is_absolute():
        raise UsageError(f"--mount {_shown(text)}: not an absolute path (where the members find the files)")
    if any(c in text for c in "\n\r\0"):
        raise UsageError(f"--mount {_shown(text)}: holds a line break")
    return mount


def listen_endpoint(option: str, endpoint: str) -> str:
    """An endpoint to listen on, with a port the members can be told: ``tcp/HOST:0`` (and
    ``tls/``) becomes a port that was free a moment ago, as the default endpoint does; port 0
    on any other protocol is refused."""
    match = _PORT_ZERO.fullmatch(endpoint)
    if match is None:
        return endpoint
    proto, host = match["proto"], match["host"]
    if proto not in ("tcp", "tls"):
        raise UsageError(f"{option} {_shown(endpoint)}: give a port (0 cannot be told to the members)")
    bare = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    family = socket.AF_INET6 if ":" in bare else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind((bare, 0))
            port = s.getsockname()[1]
    except OSError as exc:
        raise UsageError(f"{option} {_shown(endpoint)}: cannot listen ({exc.strerror or exc})") from None
    return f"{proto}/{host}:{port}{match['rest'] or ''}"


def check_wall(t_end: float, speed: float) -> None:
    """A real-time run's wall duration (t_end / speed) within the limit."""
    from etswarm.topology.limits import WALL_SECONDS

    limit = WALL_SECONDS.value()
    wall = t_end / speed
    if not wall <= limit:  # also inf
        raise UsageError(
            f"--speed {speed:g}: the run would take {wall:g} s of wall time (t_end {t_end:g} / speed), "
            f"over the limit of {limit:g} s ({WALL_SECONDS.hint()})"
        )
