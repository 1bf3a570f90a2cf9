"""The members' commands: `etswarm agent`, `record`, `router` and `credentials`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from etswarm.agents.process import add_agent_options
from etswarm.bus.options import endpoint_type, member_of
from etswarm.cli.options import SubParsers, UsageError, add_verbose
from etswarm.recorder.process import add_record_options

if TYPE_CHECKING:
    from etswarm.bus.session import Credentials


def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("agent", help="one agent process (started by `run`, or by hand to join a run)")
    add_agent_options(p)
    p.set_defaults(handler=cmd_agent)

    p = sub.add_parser("record", help="record a run to MCAP and verify its counts (started by `run`)")
    add_record_options(p)
    p.set_defaults(handler=cmd_record)

    p = sub.add_parser("router", help="a zenoh router for agents on other machines")
    p.add_argument(
        "--listen", default="tcp/0.0.0.0:7447", type=endpoint_type("--listen", listen=True),
        metavar="ENDPOINT", help="default tcp/0.0.0.0:7447",
    )  # fmt: skip
    p.add_argument(
        "--connect", action="append", type=endpoint_type("--connect"), metavar="ENDPOINT",
        help="another router to link to (repeatable): routers on several hosts make one network",
    )  # fmt: skip
    p.add_argument(
        "--credentials", type=Path, metavar="FILE", help="a secure run's router.json5 (auth, access control)"
    )
    p.set_defaults(handler=cmd_router)

    from etswarm.coordinator.group import add_group_options
    from etswarm.recorder.live_server import add_live_options

    p = sub.add_parser("agents", help="a group of agent processes on this host, started and ended together")
    add_group_options(p)
    add_verbose(p, "every agent's exit that was not 0 (else the first 10, then a tally)")
    p.set_defaults(handler=cmd_agents)

    p = sub.add_parser("live", help="serve a running swarm to Foxglove (WebSocket) as it runs")
    add_live_options(p)
    p.set_defaults(handler=cmd_live)

    p = sub.add_parser("credentials", help="make a secure run's credentials: the router's and each member's")
    p.add_argument("topology", metavar="TOPOLOGY", help="a YAML file or a built-in name")
    p.add_argument("--run-id", required=True, metavar="RUN", help="the run these credentials are for")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="the folder to write (mode 0700)")
    p.add_argument("--tls", action="store_true", help="certificates of a run CA instead of passwords")
    p.add_argument(
        "--router-host", action="append", metavar="HOST",
        help="with --tls: a name or address of the router, for its certificate (repeatable); "
        "with --routers, N=HOST names router N",
    )  # fmt: skip
    p.add_argument(
        "--routers", type=router_count, metavar="K",
        help="with --tls: K linked routers instead of one (router-1.json5 ... router-K.json5)",
    )  # fmt: skip
    p.add_argument(
        "--mount", type=Path, metavar="DIR", help="where the members find these files (e.g. /run/secrets)"
    )
    p.add_argument(
        "--compose", type=Path, metavar="FILE",
        help="also write a compose file: one service per member, each with only its own files as secrets",
    )  # fmt: skip
    p.set_defaults(handler=cmd_credentials)


def cmd_agent(args: argparse.Namespace) -> int:
    from etswarm.agents.process import agent_main

    m = member_of(args)
    return agent_main(m.run_id, args.id, m.connect, m.timeout, m.credentials)


def cmd_agents(args: argparse.Namespace) -> int:
    from etswarm.cli.printing import GroupReport
    from etswarm.coordinator.group import group_main

    spec = args.ids if args.count is None else args.count
    return group_main(  # the report lines short at any size (etswarm.cli.printing.GroupReport)
        args.run_id, args.connect, args.timeout, spec, args.logs, credentials=args.credentials,
        rate=args.rate, say=GroupReport(args.verbose),
    )  # fmt: skip


def cmd_live(args: argparse.Namespace) -> int:
    from etswarm.recorder.live_server import live_main

    return live_main(args)


def cmd_record(args: argparse.Namespace) -> int:
    from etswarm.recorder.process import record_main

    m = member_of(args)
    return record_main(m.run_id, m.connect, args.out, m.timeout, m.credentials)


def cmd_credentials(args: argparse.Namespace) -> int:
    from etswarm.cli.checks import check_mount, check_router_host, linked_hosts
    from etswarm.coordinator.launch import neighbour_ids
    from etswarm.security.credentials import members
    from etswarm.security.errors import CredentialsError
    from etswarm.security.ids import check_run_id
    from etswarm.security.write import write_credentials
    from etswarm.topology.load import load_topology

    try:
        check_run_id(args.run_id)
    except ValueError as exc:
        raise UsageError(f"--run-id: {exc}") from None
    if args.routers is not None and not args.tls:
        raise UsageError(
            f"--routers {args.routers}: linked routers need --tls (with a user and password zenoh "
            "authenticates only the router that opens a link, and the other drops all it sends)"
        )
    if args.router_host is not None and not args.tls:
        raise UsageError("--router-host: only a --tls run's router has a certificate to name it in")
    if args.routers is not None and args.compose is not None:
        raise UsageError(f"--compose: a compose file has one router; not with --routers {args.routers}")
    linked = None if args.routers is None else linked_hosts(args.routers, args.router_host)
    single = args.router_host or ["127.0.0.1", "localhost"]
    hosts = [] if linked is not None else [check_router_host(h) for h in single]
    mount = check_mount(args.mount)
    if args.out.is_symlink():
        raise UsageError(f"--out {args.out}: is a symbolic link (credentials are never written through one)")
    topology = load_topology(args.topology)
    compose = None
    if args.compose is not None:
        from etswarm.cli.compose import compose_text

        compose = compose_text(args, topology.agents)
        mount = mount or Path("/run/secrets")
        hosts += ["router"] if "router" not in hosts else []  # the router's name in the compose network
    try:
        write_credentials(args.out, args.run_id, neighbour_ids(topology), args.tls, hosts, mount, linked)
    except (ValueError, CredentialsError) as exc:
        raise UsageError(str(exc)) from None
    count = len(members(topology.agents))
    routers = "router.json5" if linked is None else f"router-1.json5 ... router-{len(linked)}.json5"
    print(f"wrote {args.out}/{routers} and the files of {count} members (mode 0600)")
    if compose is not None:
        from etswarm.cli.compose import write_compose

        write_compose(args.compose, compose)
        print(f"wrote {args.compose}: {count} services and the router, each with only its own secrets")
    return 0


def cmd_router(args: argparse.Namespace) -> int:
    import signal
    import threading

    from etswarm.bus.session import open_session, zenoh_error_text
    from etswarm.cli.checks import listen_endpoint
    from etswarm.security.credentials import loose_files, read_router
    from etswarm.security.errors import CredentialsError

    listen = listen_endpoint("--listen", args.listen)
    try:
        doc = None if args.credentials is None else read_router(args.credentials)
    except CredentialsError as exc:
        raise UsageError(str(exc)) from None
    if doc is not None and args.connect:
        check_links(args.credentials, doc, args.connect)
    if args.credentials is not None:
        warn_loose(str(args.credentials), loose_files([args.credentials]))
    try:
        session = open_session("router", listen=[listen], connect=args.connect or [], credentials=doc)
    except Exception as exc:
        raise UsageError(f"--listen {listen}: cannot listen ({zenoh_error_text(exc)})") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    linked = "".join(f", linked to {c}" for c in args.connect or [])
    print(f"zenoh router listening on {listen}{linked} (Ctrl-C to stop)", file=sys.stderr)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() untyped
    return 0


def router_count(text: str) -> int:
    """An argparse type: a number of linked routers, from 2 to :data:`etswarm.security.chain.MAX_ROUTERS`."""
    from etswarm.security.chain import MAX_ROUTERS

    if not (text.isascii() and text.isdigit() and 2 <= int(text) <= MAX_ROUTERS):
        raise argparse.ArgumentTypeError(f"must be an integer from 2 to {MAX_ROUTERS}, got {text!r}")
    return int(text)


def check_links(path: Path, doc: Credentials, connect: list[str]) -> None:
    """A secure router linked to others: only over TLS, with a linked router's file."""
    from etswarm.bus.session import kind_of
    from etswarm.security.chain import can_link

    if kind_of(doc) != "tls":
        raise UsageError(
            f"--connect: {path} is a user and password router's; linked routers need TLS "
            "(`etswarm credentials --tls --routers K`: zenoh's passwords authenticate one side of a link)"
        )
    if not can_link(doc):
        raise UsageError(
            f"--credentials {path}: a single router's file, with no certificate to link with; "
            "use a router-N.json5 of `etswarm credentials --tls --routers K`"
        )
    for endpoint in connect:
        if not endpoint.startswith("tls/"):
            raise UsageError(f"--connect {endpoint}: a TLS router links on tls/ endpoints only")


def warn_loose(where: str, loose: list[str]) -> None:
    """One line on stderr if credentials files are readable or writable by others."""
    from etswarm.security.credentials import loose_warning

    line = loose_warning(where, loose)
    if line is not None:
        print(line, file=sys.stderr)
