"""A secure run's compose file, for any topology: one service per member, each given only its
own files as compose secrets (mounted at ``/run/secrets``), plus the CA.

A scaled service cannot keep that (every replica gets the same secrets), so the file is
written out: the router (the ``eclipse/zenoh`` image), the coordinator, the recorder and one
line per agent, the common parts under a YAML anchor, so 1000 agents are some 4000 lines. It is
built as data and dumped (:mod:`etswarm.security.yaml_out`): no user text becomes YAML or a comment.
The text depends only on its arguments, never on the credentials themselves, so the committed
``docker-compose.secure.yml`` is this module's output for paper-g1 (``tests/test_compose.py``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from etswarm.security.credentials import ROUTER_FILE, USERS_FILE, members

MOUNT = "/run/secrets"  # where compose mounts a service's secrets
ROUTER_IMAGE = "eclipse/zenoh:1.10.2"  # the zenoh this project is built and tested with
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")  # fullmatch  # a compose service and secret name


def service_name_problem(agent: str) -> str | None:
    """Why agent ``agent`` cannot have a compose service and secrets of its own, or None."""
    if _NAME.fullmatch(f"agent-{agent}"):
        return None
    return f"agent id '{agent}' cannot name a compose service (letters, digits, '.', '_' and '-' only)"


def member_secrets(member: str, tls: bool) -> list[str]:
    """A member's own files: its config fragment, and with TLS its certificate, key and the CA."""
    return [f"{member}.json5", f"{member}.pem", f"{member}.key", "ca.pem"] if tls else [f"{member}.json5"]


def router_secrets(tls: bool) -> list[str]:
    """The router's files: its auth and access control, and its certificate or the user list."""
    return [ROUTER_FILE, "router.pem", "router.key", "ca.pem"] if tls else [ROUTER_FILE, USERS_FILE]


def _lit(text: str) -> str:
    """A string compose takes as it is: ``$`` is compose's interpolation mark, written ``$$``."""
    return text.replace("$", "$$")


def _lits(items: Sequence[str]) -> list[str]:
    return [_lit(i) for i in items]


def compose_file(
    topology: str, agents: Sequence[str], run_id: str, tls: bool, secrets_dir: str, command: str,
    file_name: str, topology_file: str | None = None,
) -> str:  # fmt: skip
    """The compose file's text: a document built as data and dumped (:mod:`etswarm.security.yaml_out`),
    every value from the user escaped for compose (``$`` as ``$$``), no user text in a comment.

    ``topology`` is what the coordinator is given (a built-in name, or the path it sees the file
    at); ``topology_file``, if the topology is a file, is that file relative to the compose
    file, mounted read-only at ``topology``. ``secrets_dir`` is the credentials folder relative
    to the compose file; ``command`` is the `etswarm credentials` line that writes both and
    ``file_name`` the compose file's name (both kept in ``x-written-by``).
    """
    from etswarm.security.yaml_out import Flow, anchored, dump_compose

    proto = "tls" if tls else "tcp"
    router = f"{proto}/router:7447"
    member = anchored({
        "build": ".", "image": "etswarm:latest", "depends_on": Flow(["router"]),
        "environment": {"PYTHONUNBUFFERED": "1"},
    })  # fmt: skip
    coordinator = ["etswarm", "run", _lit(topology), "--x0-seed", "0", "--run-id", _lit(run_id),
                   "--clock", "${ETSWARM_CLOCK:-virtual}", "--secure", *(["--tls"] if tls else []),
                   "--credentials", MOUNT, "--connect", router, "--external", "--out",
                   _lit("/out/" + run_id), "--force"]  # fmt: skip
    volumes = ["./out:/out"] + ([_lit(f"{topology_file}:{topology}:ro")] if topology_file is not None else [])
    recorder = ["etswarm", "record", "--run-id", _lit(run_id), "--connect", router, "--credentials",
                f"{MOUNT}/recorder.json5", "--out", _lit(f"/out/{run_id}/recording.mcap"), "--timeout", "60"]
    router_cmd = ["-c", f"{MOUNT}/{ROUTER_FILE}", "--listen", f"{proto}/0.0.0.0:7447"]
    # no shared memory and room for more than zenoh's 1000 sessions, as bus/session.py sets
    router_cmd += ["--no-multicast-scouting", "--cfg=transport/shared_memory/enabled:false",
                   "--cfg=transport/unicast/max_sessions:1000100"]  # fmt: skip
    services: dict[str, object] = {
        "router": {"image": ROUTER_IMAGE, "command": Flow(router_cmd), "ports": Flow(["7447:7447"]),
                   "secrets": Flow(router_secrets(tls))},
        "coordinator": {"<<": member, "command": Flow(coordinator), "volumes": Flow(volumes),
                        "secrets": Flow(member_secrets("coordinator", tls))},
        "recorder": {"<<": member, "command": Flow(recorder), "volumes": Flow(["./out:/out"]),
                     "secrets": Flow(member_secrets("recorder", tls))},
    }  # fmt: skip
    for a in agents:
        m = f"agent-{a}"
        cmd = ["etswarm", "agent", "--run-id", _lit(run_id), "--id", _lit(a), "--connect", router]
        cmd += ["--credentials", f"{MOUNT}/{m}.json5", "--timeout", "60"]
        services[m] = Flow({"<<": member, "secrets": _lits(member_secrets(m, tls)), "command": cmd})
    files = dict.fromkeys(router_secrets(tls))  # in order, each once
    for m in members(agents):
        files.update(dict.fromkeys(member_secrets(m, tls)))
    doc = {
        "x-written-by": {"command": _lit(command), "then": _lit(f"docker compose -f {file_name} up --build")},
        "x-member": member,
        "services": services,
        "secrets": {f: Flow({"file": _lit(f"{secrets_dir}/{f}")}) for f in files},
    }
    mode = "mutual TLS on every link" if tls else "user and password (traffic not encrypted)"
    return HEADER.format(mode=mode) + dump_compose(doc)


# The comment at the top: the project's words only (what the run is, and the command that wrote
# the file, are values of x-written-by, dumped like every other value).
HEADER = """\
# A secure swarm in containers, written by `etswarm credentials --compose` (x-written-by: the
# command, then how to start it). Members authenticate by
# {mode}; the router's access control is least privilege, default deny.
# Each service gets only its own files as compose secrets (mounted under /run/secrets); no
# password or key is on a command line. A secure member has files of its own, so there is no
# scaled service of agents that claim ids: one service per agent. tests/test_compose.py runs
# these commands locally. Do not edit: write it again with the command in x-written-by.
"""
