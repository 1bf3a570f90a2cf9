"""A secure run's compose file, for any topology: one service per member, each given only its
own files as compose secrets (mounted at ``/run/secrets``), plus the CA.

A scaled service cannot keep that (every replica gets the same secrets), so the file is
written out: the router (the ``eclipse/zenoh`` image), the coordinator, the recorder and one
line per agent, the common parts under YAML anchors, so 1000 agents are some 4000 short lines.
The text depends only on its arguments, never on the credentials themselves, so the committed
``docker-compose.secure.yml`` is this module's output for paper-g1 (``tests/test_compose.py``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

from etswarm.security.credentials import ROUTER_FILE, USERS_FILE, members

MOUNT = "/run/secrets"  # where compose mounts a service's secrets
ROUTER_IMAGE = "eclipse/zenoh:1.10.2"  # the zenoh this project is built and tested with
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")  # a compose service and secret name


def service_name_problem(agent: str) -> str | None:
    """Why agent ``agent`` cannot have a compose service and secrets of its own, or None."""
    if _NAME.match(f"agent-{agent}"):
        return None
    return f"agent id '{agent}' cannot name a compose service (letters, digits, '.', '_' and '-' only)"


def _q(text: str) -> str:
    """A YAML flow scalar: JSON's string quoting is valid YAML."""
    return json.dumps(text)


def _list(items: Sequence[str]) -> str:
    return "[" + ", ".join(_q(i) for i in items) + "]"


def member_secrets(member: str, tls: bool) -> list[str]:
    """A member's own files: its config fragment, and with TLS its certificate, key and the CA."""
    return [f"{member}.json5", f"{member}.pem", f"{member}.key", "ca.pem"] if tls else [f"{member}.json5"]


def router_secrets(tls: bool) -> list[str]:
    """The router's files: its auth and access control, and its certificate or the user list."""
    return [ROUTER_FILE, "router.pem", "router.key", "ca.pem"] if tls else [ROUTER_FILE, USERS_FILE]


def compose_file(
    topology: str, agents: Sequence[str], run_id: str, tls: bool, secrets_dir: str, command: str,
    file_name: str, topology_file: str | None = None,
) -> str:  # fmt: skip
    """The compose file's text.

    ``topology`` is what the coordinator is given (a built-in name, or the path it sees the file
    at); ``topology_file``, if the topology is a file, is that file relative to the compose
    file, mounted read-only at ``topology``. ``secrets_dir`` is the credentials folder relative
    to the compose file; ``command`` is the `etswarm credentials` line that writes both and
    ``file_name`` the compose file's name.
    """
    proto = "tls" if tls else "tcp"
    router = f"{proto}/router:7447"
    mode = "mutual TLS on every link, each member known to the router by its certificate"
    if not tls:
        mode = "each member known to the router by its user and password (traffic not encrypted)"
    own = _q(f"{MOUNT}/{{member}}.json5")
    lines = [
        f"# A secure swarm in containers for {topology} ({len(agents)} agents), run id {run_id}:",
        f"# {mode},",
        "# and the router's access control (least privilege, default deny). Written by",
        "#",
        f"#   {command}",
        f"#   docker compose -f {file_name} up --build",
        "#",
        "# Each service gets only its own files as compose secrets (mounted under /run/secrets); no",
        "# password or key is on a command line. A secure member has files of its own, so there is no",
        "# scaled service of agents that claim ids: one service per agent. tests/test_compose.py runs",
        "# these commands locally. Do not edit: write it again with the command above.",
        "x-member: &member",
        "  build: .",
        "  image: etswarm:latest",
        "  depends_on: [router]",
        "  environment:",
        '    PYTHONUNBUFFERED: "1"',
        "",
        "services:",
        "  router:",
        f"    image: {ROUTER_IMAGE}",
        "    # No shared memory (past ~350 sessions its handshake refuses joins) and room for more than",
        "    # zenoh's default of 1000 sessions: bus/session.py sets the same for etswarm's own routers.",
        f'    command: ["-c", {_q(MOUNT + "/" + ROUTER_FILE)}, "--listen", "{proto}/0.0.0.0:7447", '
        '"--no-multicast-scouting",',
        '              "--cfg=transport/shared_memory/enabled:false",',
        '              "--cfg=transport/unicast/max_sessions:1000100"]',
        '    ports: ["7447:7447"]',
        f"    secrets: {_list(router_secrets(tls))}",
        "",
        "  coordinator:",
        "    <<: *member",
        f'    command: ["etswarm", "run", {_q(topology)}, "--x0-seed", "0", "--run-id", {_q(run_id)},',
        '              "--clock", "${ETSWARM_CLOCK:-virtual}", "--secure",'
        + (' "--tls",' if tls else "")
        + f' "--credentials", "{MOUNT}",',
        f'              "--connect", "{router}", "--external", "--out", {_q("/out/" + run_id)}, "--force"]',
        '    volumes: ["./out:/out"'
        + (f", {_q(topology_file + ':' + topology + ':ro')}" if topology_file is not None else "")
        + "]",
        f"    secrets: {_list(member_secrets('coordinator', tls))}",
        "",
        "  recorder:",
        "    <<: *member",
        f'    command: ["etswarm", "record", "--run-id", {_q(run_id)}, "--connect", "{router}",',
        f'              "--credentials", {own.format(member="recorder")},',
        f'              "--out", {_q("/out/" + run_id + "/recording.mcap")}, "--timeout", "60"]',
        '    volumes: ["./out:/out"]',
        f"    secrets: {_list(member_secrets('recorder', tls))}",
        "",
    ]
    for a in agents:
        m = f"agent-{a}"
        cmd = ["etswarm", "agent", "--run-id", run_id, "--id", a, "--connect", router]
        cmd += ["--credentials", f"{MOUNT}/{m}.json5", "--timeout", "60"]
        lines.append(
            f"  {m}: {{<<: *member, secrets: {_list(member_secrets(m, tls))}, command: {_list(cmd)}}}"
        )
    lines += ["", "secrets:"]
    files = dict.fromkeys(router_secrets(tls))  # in order, each once
    for m in members(agents):
        files.update(dict.fromkeys(member_secrets(m, tls)))
    lines += [f"  {f}: {{file: {_q(secrets_dir + '/' + f)}}}" for f in files]
    return "\n".join(lines) + "\n"
