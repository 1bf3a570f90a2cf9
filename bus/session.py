"""Zenoh session configuration, in one place.

Router, peer and client modes; explicit endpoints; multicast scouting always off. A Python
session in router mode is a full router, so ``etswarm run`` embeds one and needs no zenohd.
"""

from __future__ import annotations

import json
import socket
from typing import Any, Literal

Mode = Literal["router", "peer", "client"]


def session_config(
    mode: Mode,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    connect_timeout_ms: int = 10_000,
) -> Any:
    """A ``zenoh.Config`` for ``mode`` with the given endpoints and scouting off."""
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "true" if mode == "router" else "false")
    cfg.insert_json5("listen/endpoints", json.dumps(listen or []))
    cfg.insert_json5("connect/endpoints", json.dumps(connect or []))
    if mode == "router":
        # The router stamps every sample with its HLC time: the recorder's receive times.
        cfg.insert_json5("timestamping/enabled", "true")
    if connect:
        # Clients fail at once if the router is not up yet; wait for it up to the timeout.
        cfg.insert_json5("connect/timeout_ms", str(connect_timeout_ms))
        cfg.insert_json5("connect/exit_on_failure", "true")
    return cfg


def open_session(
    mode: Mode,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    connect_timeout_ms: int = 10_000,
) -> Any:
    """Open a zenoh session (close it, or use it as a context manager)."""
    import zenoh

    return zenoh.open(
        session_config(mode, listen=listen, connect=connect, connect_timeout_ms=connect_timeout_ms)
    )


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/host:port`` endpoint on a port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"
