"""Zenoh session configuration, in one place.

Router, peer and client modes; explicit endpoints; multicast scouting always off. A Python
session in router mode is a full router, so ``etswarm run`` embeds one and needs no zenohd.
"""

from __future__ import annotations

import functools
import json
import os
import socket
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from etswarm.bus.data import at

if TYPE_CHECKING:
    import zenoh

    from etswarm.bus.transport import ZenohBus

Credentials = dict[str, object]  # a credentials document as zenoh reads it (etswarm.security.credentials)

Mode = Literal["router", "peer", "client"]

# As many sessions as the largest swarm a topology may have (the ceiling of ETSWARM_MAX_AGENTS,
# 10^6) and the run's other members; a limit only, it costs nothing.
ROUTER_MAX_SESSIONS = 1_000_100


def session_config(
    mode: Mode,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    connect_timeout_ms: int = 10_000,
    credentials: Credentials | None = None,
) -> zenoh.Config:
    """A ``zenoh.Config`` for ``mode`` with the given endpoints and scouting off; with
    ``credentials`` (:mod:`etswarm.security.credentials`: a member's user and password, or the router's user
    dictionary and access control)."""
    import zenoh

    cfg = zenoh.Config()
    if credentials is not None:
        apply_credentials(cfg, credentials)
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "true" if mode == "router" else "false")
    # Shared memory off: every sample here is small, and zenoh's SHM handshake takes counters from
    # the router's one auth segment (762 of them): past about 350 sessions the router closes every
    # new session at its OpenSyn (reason GENERIC) and the client retries forever. Measured on
    # 1.10.2 with bare clients: 355 of 400 join with it, 1000 of 1000 (in 36 s) without.
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(listen or []))
    cfg.insert_json5("connect/endpoints", json.dumps(connect or []))
    if mode == "router":
        # The router stamps every sample with its HLC time: the recorder's receive times.
        cfg.insert_json5("timestamping/enabled", "true")
        # zenoh's default of 1000 sessions refuses the 1001st member (reason INVALID, at its
        # OpenSyn) and the client retries until its timeout: 1000 agents and a recorder need more.
        cfg.insert_json5("transport/unicast/max_sessions", str(ROUTER_MAX_SESSIONS))
    if connect and mode == "router":
        # A router linked to others keeps trying its links in the background (a router of the
        # chain may start after this one, or restart); measured here: -1 opens in 0.5 s and links
        # once the other router is up, 0 never retries.
        cfg.insert_json5("connect/timeout_ms", "-1")
        cfg.insert_json5("connect/exit_on_failure", "false")
    elif connect:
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
    credentials: Credentials | None = None,
    log: Path | None = None,
) -> zenoh.Session:
    """Open a zenoh session (close it, or use it as a context manager). With RUST_LOG set (for
    example ``RUST_LOG=zenoh_transport=debug``) zenoh's own log goes to ``log``, or to stderr
    (a child of `run`: its log file), never onto stdout and never blocking
    (:mod:`etswarm.bus.streams`); the first session of a process decides where."""
    import zenoh

    _zenoh_log(log)
    return zenoh.open(
        session_config(
            mode, listen=listen, connect=connect, connect_timeout_ms=connect_timeout_ms,
            credentials=credentials,
        )
    )


@functools.cache
def _zenoh_log(log: Path | None = None) -> None:
    """zenoh's own log, if RUST_LOG asks for it, off stdout (:mod:`etswarm.bus.streams`): once a
    process, whatever it opens."""
    import zenoh

    if os.environ.get("RUST_LOG"):
        from etswarm.bus.streams import divert_native_stdout

        divert_native_stdout(log)
        zenoh.init_log_from_env_or("error")


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/host:port`` endpoint on a port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"


class RouterUnreachable(RuntimeError):
    """No zenoh router answered at the endpoint within the timeout."""


def zenoh_error_text(exc: BaseException) -> str:
    """The first clause of a zenoh error, without the Rust source location it ends with."""
    return str(exc).split(" at ", 1)[0]


def connect_bus(
    connect: str, timeout_s: float, credentials: Credentials | None = None, log: Path | None = None
) -> ZenohBus:
    """A :class:`etswarm.bus.transport.ZenohBus` on a client session to the router at ``connect``
    (``log``: where zenoh's own log goes, :func:`open_session`)."""
    from etswarm.bus.transport import ZenohBus

    try:
        session = open_session(
            "client", connect=[connect], connect_timeout_ms=int(timeout_s * 1000), credentials=credentials,
            log=log,
        )  # fmt: skip
    except Exception as exc:  # zenoh.ZError is the only kind raised here
        why = zenoh_error_text(exc)
        if credentials is not None:  # a router that refuses a login looks the same as none
            why += f"; or it refused the credentials of '{who(credentials)}'"
        raise RouterUnreachable(f"cannot reach a router at {connect} ({why})") from None
    return ZenohBus(session)


def exit_on_sigterm() -> None:
    """Turn the first SIGTERM (or SIGINT) into SystemExit, so that ``finally`` blocks close the
    zenoh session; later ones are only noted (:mod:`etswarm.bus.shutdown`, rule 1)."""
    from etswarm.bus.shutdown import exit_status, install

    install(exit_status)


def kind_of(doc: Credentials) -> str:
    """``usrpwd`` or ``tls``: how a credentials document authenticates."""
    transport = doc.get("transport")
    return "tls" if isinstance(transport, dict) and "link" in transport else "usrpwd"


def who(doc: Credentials) -> str:
    """The member a fragment names (its user, or its certificate's file name)."""
    if kind_of(doc) == "tls":
        return Path(str(at(doc, "transport", "link", "tls", "connect_certificate"))).stem
    return str(at(doc, "transport", "auth", "usrpwd", "user"))


def apply_credentials(cfg: zenoh.Config, doc: Credentials) -> None:
    """Insert a credentials document (member or router) into a ``zenoh.Config``."""
    section = "link/tls" if kind_of(doc) == "tls" else "auth/usrpwd"
    a, b = section.split("/")
    fields = at(doc, "transport", a, b)
    for key, value in fields.items() if isinstance(fields, dict) else ():
        cfg.insert_json5(f"transport/{section}/{key}", json.dumps(value))
    if "access_control" in doc:
        cfg.insert_json5("access_control", json.dumps(doc["access_control"]))
