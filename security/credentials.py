"""A run's credentials and the router's access control, in zenoh's own formats .

Nothing here is security of our own: zenoh's router authenticates every member by user name
and password (``transport/auth/usrpwd``) and drops, per member and key expression, every
message its access control does not allow (``access_control``, default deny). This module
only derives those two from the topology, least privilege, and writes them where a deployment
expects them:

* ``DIR/router.json5``: the router's auth (a ``dictionary_file``, ``DIR/users.txt``) and its
  access control;
* ``DIR/<member>.json5``: the config fragment each member joins with (its user and password),
  loadable with ``zenoh.Config.from_file``. Members: ``coordinator``, ``recorder``,
  ``agent-<id>``.

Folder 0700, files 0600; a password is never on a command line, in a log, a recording or a
summary. Rules per member, on the run's keys only (``etswarm/<run>/...``):

* agent i: put its own ``agent/<i>/state|plan|summary|fault``, declare ``alive/agent/<i>``,
  query ``config/<i>``, subscribe to its neighbours' ``state``, its ``clock/<i>``, ``control``,
  and watch the coordinator's token;
* coordinator: put ``clock/*`` and ``control``; serve and answer ``config/*`` and ``run``;
  subscribe to plans, summaries, faults and the recorder's report; tokens;
* recorder: subscribe to everything of its run, put ``recorder/report``, query ``run``, declare
  its token and watch the coordinator's.

What the router sends a member (egress) is allowed on the run's keys: a member receives only
what it was allowed to subscribe to or ask for.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bus.keys import RunKeys
from bus.session import kind_of

ROUTER_FILE = "router.json5"
USERS_FILE = "users.txt"


class CredentialsError(ValueError):
    """A credentials folder or file that cannot be used; the text names it, in one line."""


def members(agents: Sequence[str]) -> list[str]:
    """Every member of a run: the coordinator, the recorder and one per agent."""
    return ["coordinator", "recorder", *(f"agent-{a}" for a in agents)]


def _rule(
    rule_id: str, messages: list[str], keys: list[str], flows: tuple[str, ...] = ("ingress",)
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": messages,
        "flows": list(flows),
        "permission": "allow",
        "key_exprs": keys,
    }


def access_control(
    run_id: str, neighbours: Mapping[str, Sequence[str]], subject: str = "usernames"
) -> dict[str, Any]:
    """The router's ``access_control`` for a run: least privilege, default deny."""
    k = RunKeys(run_id)
    root = k.root
    rules = [
        _rule(
            "deliver",
            [
                "put",
                "reply",
                "liveliness_token",
                "declare_subscriber",
                "declare_queryable",
                "query",
                "liveliness_query",
                "declare_liveliness_subscriber",
            ],
            [k.everything],
            flows=("egress",),
        ),
        _rule("coordinator-put", ["put"], [f"{root}/clock/*", k.control]),
        _rule("coordinator-serve", ["declare_queryable", "reply"], [f"{root}/config/*", k.run]),
        _rule(
            "coordinator-listen",
            ["declare_subscriber"],
            [f"{root}/agent/*/plan", f"{root}/agent/*/summary", k.recorder_report],
        ),
        _rule(
            "coordinator-tokens",
            ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
            [f"{root}/alive/**"],
        ),
        _rule("recorder-listen", ["declare_subscriber"], [k.everything]),
        _rule("recorder-put", ["put"], [k.recorder_report]),
        _rule("recorder-ask", ["query"], [k.run]),
        _rule("recorder-token", ["liveliness_token"], [k.alive("recorder", run_id)]),
        _rule(
            "watch-coordinator",
            ["declare_liveliness_subscriber", "liveliness_query"],
            [k.alive("coordinator", "*")],
        ),
    ]
    subjects = [{"id": m, subject: [m]} for m in members(list(neighbours))]  # usernames or cert names
    policies = [
        {
            "id": "coordinator",
            "rules": [
                "deliver",
                "coordinator-put",
                "coordinator-serve",
                "coordinator-listen",
                "coordinator-tokens",
            ],
            "subjects": ["coordinator"],
        },
        {
            "id": "recorder",
            "rules": [
                "deliver",
                "recorder-listen",
                "recorder-put",
                "recorder-ask",
                "recorder-token",
                "watch-coordinator",
            ],
            "subjects": ["recorder"],
        },
    ]
    for agent, nbrs in neighbours.items():
        m = f"agent-{agent}"
        own = [k.state(agent), k.plan(agent), k.summary(agent), k.fault(agent)]
        rules += [
            _rule(f"{m}-put", ["put"], own),
            _rule(f"{m}-token", ["liveliness_token"], [k.alive("agent", agent)]),
            _rule(f"{m}-ask", ["query"], [k.config(agent)]),
            _rule(
                f"{m}-listen",
                ["declare_subscriber"],
                [*(k.state(j) for j in nbrs), k.clock(agent), k.control],
            ),
        ]
        policies.append(
            {
                "id": m,
                "subjects": [m],
                "rules": [
                    "deliver",
                    f"{m}-put",
                    f"{m}-token",
                    f"{m}-ask",
                    f"{m}-listen",
                    "watch-coordinator",
                ],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` with mode 0600 from the start (never readable by others)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def write_credentials(
    out: Path,
    run_id: str,
    neighbours: Mapping[str, Sequence[str]],
    tls: bool = False,
    router_hosts: Sequence[str] = ("127.0.0.1", "localhost"),
    mount: Path | None = None,
) -> Path:
    """Make a run's credentials folder (module docstring); ``neighbours``: agent -> its neighbours.

    With ``tls`` every member is a certificate of a run CA (:mod:`security.tls`) instead of a user
    and password, and the access control names members by their certificates' common names;
    ``router_hosts`` are the names and addresses the members reach the router by. ``mount``
    is where the members will find these files, if not here (a container's ``/run/secrets``).
    """
    everyone = members(list(neighbours))
    try:
        out.mkdir(parents=True, exist_ok=True, mode=0o700)
        os.chmod(out, 0o700)
        folder = mount if mount is not None else out.resolve()
        acl = access_control(run_id, neighbours, "cert_common_names" if tls else "usernames")
        if tls:
            from security.tls import write_certificates

            write_certificates(out, everyone, router_hosts)
            ca = str(folder / "ca.pem")
            router_tls = {
                "root_ca_certificate": ca,
                "listen_private_key": str(folder / "router.key"),
                "listen_certificate": str(folder / "router.pem"),
                "enable_mtls": True,
            }
            router: dict[str, Any] = {"transport": {"link": {"tls": router_tls}}, "access_control": acl}
            fragments = {
                m: {
                    "transport": {
                        "link": {
                            "tls": {
                                "root_ca_certificate": ca,
                                "connect_private_key": str(folder / f"{m}.key"),
                                "connect_certificate": str(folder / f"{m}.pem"),
                                "enable_mtls": True,  # else the client presents no certificate
                            }
                        }
                    }
                }
                for m in everyone
            }
        else:
            passwords = {m: secrets.token_urlsafe(24) for m in everyone}
            _write_private(out / USERS_FILE, "".join(f"{m}:{pw}\n" for m, pw in passwords.items()))
            usrpwd = {"dictionary_file": str(folder / USERS_FILE)}
            router = {"transport": {"auth": {"usrpwd": usrpwd}}, "access_control": acl}
            fragments = {
                m: {"transport": {"auth": {"usrpwd": {"user": m, "password": pw}}}}
                for m, pw in passwords.items()
            }
        _write_private(out / ROUTER_FILE, json.dumps(router, indent=2) + "\n")
        for m, fragment in fragments.items():
            _write_private(out / f"{m}.json5", json.dumps(fragment, indent=2) + "\n")
    except OSError as exc:
        raise CredentialsError(f"{out}: cannot write the credentials ({exc.strerror or exc})") from None
    return out


def read_member(path: Path) -> dict[str, Any]:
    """A member's fragment (user and password, or TLS files), checked; CredentialsError names it."""
    doc: dict[str, Any] = _read(path)
    transport = doc.get("transport") if isinstance(doc, dict) else None
    if isinstance(transport, dict) and isinstance(transport.get("link"), dict):
        tls = transport["link"].get("tls")
        files = ("root_ca_certificate", "connect_private_key", "connect_certificate")
        if not isinstance(tls, dict) or not all(isinstance(tls.get(k), str) for k in files):
            raise CredentialsError(f"{path}: not a member's credentials (transport/link/tls files)")
        for k in files:
            _readable(path, Path(tls[k]))
        return doc
    usrpwd = transport.get("auth", {}).get("usrpwd", {}) if isinstance(transport, dict) else None
    if not isinstance(usrpwd, dict) or not all(isinstance(usrpwd.get(k), str) for k in ("user", "password")):
        raise CredentialsError(
            f"{path}: not a member's credentials (transport/auth/usrpwd user and password)"
        )
    return doc


def read_router(path: Path) -> dict[str, Any]:
    """The router's auth (a user dictionary or TLS files) and access control, checked."""
    doc: dict[str, Any] = _read(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("access_control"), dict):
        raise CredentialsError(f"{path}: not a router's credentials (no access_control)")
    try:
        if kind_of(doc) == "tls":
            tls = doc["transport"]["link"]["tls"]
            for k in ("root_ca_certificate", "listen_private_key", "listen_certificate"):
                _readable(path, Path(tls[k]))
        else:
            usrpwd = doc["transport"]["auth"]["usrpwd"]
            dictionary = Path(usrpwd["dictionary_file"])
            if not dictionary.is_absolute():
                dictionary = path.parent / dictionary
            _readable(path, dictionary)
            usrpwd["dictionary_file"] = str(dictionary)
    except (KeyError, TypeError):
        raise CredentialsError(
            f"{path}: not a router's credentials (usrpwd dictionary or TLS files)"
        ) from None
    return doc


def _readable(source: Path, path: Path) -> None:
    if not os.access(path, os.R_OK):
        raise CredentialsError(f"{source}: {path} cannot be read")


def _read(path: Path) -> Any:
    try:
        if path.stat().st_size > 1 << 20:
            raise CredentialsError(f"{path}: larger than 1 MiB; not a credentials file")
        return json.loads(path.read_text())
    except OSError as exc:
        raise CredentialsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except (ValueError, RecursionError):
        raise CredentialsError(f"{path}: not JSON5 as etswarm writes it (JSON)") from None


def check_folder(folder: Path, run_id: str, agents: Sequence[str]) -> None:
    """CredentialsError unless ``folder`` holds the router's and every member's file, for this run."""
    if not folder.is_dir():
        raise CredentialsError(f"--credentials {folder}: not a folder (make one with `etswarm credentials`)")
    router = read_router(folder / ROUTER_FILE)
    keys = [k for rule in router["access_control"].get("rules", []) for k in rule.get("key_exprs", [])]
    if not any(k.startswith(f"{RunKeys(run_id).root}/") for k in keys):
        raise CredentialsError(f"--credentials {folder}: made for another run id than '{run_id}'")
    for m in members(agents):
        read_member(folder / f"{m}.json5")
