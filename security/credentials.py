"""A run's credentials and the router's access control, in zenoh's own formats .

Nothing here is security of our own: zenoh's router authenticates every member by user name
and password (``transport/auth/usrpwd``) and drops, per member and key expression, every
message its access control does not allow (``access_control``, default deny). This module
only derives those two from the topology, least privilege, and writes them where a deployment
expects them:

* ``DIR/router.json5``: the router's auth (a ``dictionary_file``, ``DIR/users.txt``) and its
  access control; for routers linked over TLS, ``DIR/router-<n>.json5`` each instead
  (:mod:`etswarm.security.chain`);
* ``DIR/<member>.json5``: the config fragment each member joins with (its user and password),
  loadable with ``zenoh.Config.from_file``. Members: ``coordinator``, ``recorder``,
  ``agent-<id>``.

Folder 0700, files 0600, written by :mod:`etswarm.security.write` (never through a link); a password is
never on a command line, in a log, a recording or a summary. Files are read only if they are
regular files within their size limit (a FIFO or ``/dev/zero`` is refused, never read), and a
folder is checked against the run it is used for: its access control must be the one this
module derives from the run id and the topology (:func:`check_folder`).

Rules per member, on the run's keys only (``etswarm/<run>/...``):

* agent i: put its own ``agent/<i>/state|plan|summary|fault|log``, declare ``alive/agent/<i>``,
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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from etswarm.bus.data import at
from etswarm.bus.keys import RunKeys
from etswarm.bus.session import Credentials, kind_of
from etswarm.security.errors import CredentialsError

ROUTER_FILE = "router.json5"
USERS_FILE = "users.txt"


def members(agents: Sequence[str]) -> list[str]:
    """Every member of a run: the coordinator, the recorder and one per agent."""
    return ["coordinator", "recorder", *(f"agent-{a}" for a in agents)]


def _rule(
    rule_id: str, messages: list[str], keys: list[str], flows: tuple[str, ...] = ("ingress",)
) -> Credentials:
    return {
        "id": rule_id,
        "messages": messages,
        "flows": list(flows),
        "permission": "allow",
        "key_exprs": keys,
    }


def access_control(
    run_id: str, neighbours: Mapping[str, Sequence[str]], subject: str = "usernames"
) -> Credentials:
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
        own = [k.state(agent), k.plan(agent), k.summary(agent), k.fault(agent), k.log(agent)]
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


MEMBER_FILE_BYTES = 1 << 20  # a member's file is a few hundred bytes; a key or certificate less


def router_file_bytes() -> int:
    """The limit of a router's file (and its user dictionary), which grows with the network (its
    access control has rules per agent: 17 MB for random-10000): 64 MiB per 10,000 agents the
    agent limit allows (64 MiB at the default limit)."""
    from etswarm.topology.limits import max_agents

    return (64 << 20) * max(1, -(-max_agents() // 10_000))


def read_member(path: Path) -> Credentials:
    """A member's fragment (user and password, or TLS files), checked; CredentialsError names it."""
    doc = _read(path, MEMBER_FILE_BYTES)
    usrpwd_needed = f"{path}: not a member's credentials (transport/auth/usrpwd user and password)"
    if not isinstance(doc, dict):
        raise CredentialsError(usrpwd_needed)
    transport = doc.get("transport")
    if isinstance(transport, dict) and isinstance(transport.get("link"), dict):
        tls = transport["link"].get("tls")
        files = ("root_ca_certificate", "connect_private_key", "connect_certificate")
        if not isinstance(tls, dict) or not all(isinstance(tls.get(k), str) for k in files):
            raise CredentialsError(f"{path}: not a member's credentials (transport/link/tls files)")
        for k in files:
            _readable(path, Path(tls[k]), MEMBER_FILE_BYTES)
        return doc
    auth = transport.get("auth") if isinstance(transport, dict) else None
    usrpwd = auth.get("usrpwd") if isinstance(auth, dict) else None
    if not isinstance(usrpwd, dict) or not all(isinstance(usrpwd.get(k), str) for k in ("user", "password")):
        raise CredentialsError(
            f"{path}: not a member's credentials (transport/auth/usrpwd user and password)"
        )
    return doc


def read_router(path: Path) -> Credentials:
    """The router's auth (a user dictionary or TLS files) and access control, checked."""
    doc = _read(path, router_file_bytes())
    if not isinstance(doc, dict) or not isinstance(doc.get("access_control"), dict):
        raise CredentialsError(f"{path}: not a router's credentials (no access_control)")
    try:
        if kind_of(doc) == "tls":
            tls = at(doc, "transport", "link", "tls")
            if not isinstance(tls, dict):
                raise TypeError("transport/link/tls is not a map")
            linked = ("connect_private_key", "connect_certificate") if "connect_certificate" in tls else ()
            for k in ("root_ca_certificate", "listen_private_key", "listen_certificate", *linked):
                _readable(path, Path(tls[k]), MEMBER_FILE_BYTES)
        else:
            usrpwd = at(doc, "transport", "auth", "usrpwd")
            if not isinstance(usrpwd, dict):
                raise TypeError("transport/auth/usrpwd is not a map")
            dictionary = Path(usrpwd["dictionary_file"])
            if not dictionary.is_absolute():
                dictionary = path.parent / dictionary
            _readable(path, dictionary, router_file_bytes())
            usrpwd["dictionary_file"] = str(dictionary)
    except (KeyError, TypeError, AttributeError):
        raise CredentialsError(
            f"{path}: not a router's credentials (usrpwd dictionary or TLS files)"
        ) from None
    return doc


def _readable(source: Path, path: Path, limit: int) -> None:
    """A file zenoh will read (a key, a certificate, the user dictionary): a regular file within
    ``limit`` that we may read (zenoh would block on a FIFO, or read /dev/zero for ever)."""
    from etswarm.topology.limits import not_regular, size_text

    try:
        st = os.stat(path)
    except OSError:
        raise CredentialsError(f"{source}: {path} cannot be read") from None
    why = not_regular(st.st_mode)
    if why is None and st.st_size > limit:
        why = f"larger than {size_text(limit)}"
    if why is not None:
        raise CredentialsError(f"{source}: {path}: {why}; not a credentials file")
    if not os.access(path, os.R_OK):
        raise CredentialsError(f"{source}: {path} cannot be read")


def _read(path: Path, limit: int) -> object:
    """A credentials file's JSON: only a regular file, its size checked before it is read."""
    from etswarm.topology.limits import FileRefused, read_regular

    try:
        data = read_regular(path, limit)
    except FileRefused as exc:
        raise CredentialsError(f"{path}: {exc}; not a credentials file") from None
    except OSError as exc:
        raise CredentialsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        doc: object = json.loads(data)
    except (ValueError, RecursionError):
        raise CredentialsError(f"{path}: not JSON5 as etswarm writes it (JSON)") from None
    return doc


def _canonical(acl: Any) -> Any:
    """An access control as sets (so that the order of rules, subjects or keys does not count)."""

    def keyed(items: Any, fields: tuple[str, ...]) -> dict[str, tuple[Any, ...]]:
        out = {}
        for item in items:
            out[str(item["id"])] = tuple(
                frozenset(v) if isinstance(v, list) else v for v in (item.get(f) for f in fields)
            )
        return out

    return (
        acl.get("enabled"), acl.get("default_permission"),
        keyed(acl.get("rules", []), ("messages", "flows", "permission", "key_exprs")),
        keyed(acl.get("subjects", []), ("usernames", "cert_common_names")),
        keyed(acl.get("policies", []), ("rules", "subjects")),
    )  # fmt: skip


def check_folder(folder: Path, run_id: str, neighbours: Mapping[str, Sequence[str]]) -> list[str]:
    """CredentialsError unless ``folder`` holds the router's (or each linked router's,
    :mod:`etswarm.security.chain`) and every member's file, made for this run id *and this topology*:
    its access control must be the one :func:`access_control` derives from them (the agents and
    each one's neighbours), so credentials made for another network are refused, not run until
    they stall. Returns the files that others may read or write (to warn about)."""
    from etswarm.security.chain import add_routers, linked_files, linked_names, router_names

    if not folder.is_dir():
        raise CredentialsError(f"--credentials {folder}: not a folder (make one with `etswarm credentials`)")
    linked = linked_files(folder)
    for where in linked or [folder / ROUTER_FILE]:
        router = read_router(where)
        acl = router["access_control"]
        if not isinstance(acl, dict):  # read_router checked it: a map
            raise CredentialsError(f"{where}: not a router's credentials (no access_control)")
        rules = acl.get("rules")
        keys = [k for rule in (rules if isinstance(rules, list) else []) if isinstance(rule, dict)
                for k in rule.get("key_exprs", []) if isinstance(k, str)]  # fmt: skip
        if not any(k.startswith(f"{RunKeys(run_id).root}/") for k in keys):
            raise CredentialsError(f"--credentials {folder}: made for another run id than '{run_id}'")
        subject = "cert_common_names" if kind_of(router) == "tls" else "usernames"
        expected = access_control(run_id, neighbours, subject)
        try:
            if linked:  # the members' rules and the routers beside it
                other_routers = add_routers(expected, run_id, linked_names(acl))
                expected = add_routers(expected, run_id, router_names(len(linked)))
                if _canonical(acl) == _canonical(other_routers) != _canonical(expected):
                    raise CredentialsError(
                        f"--credentials {folder}: {where.name} was made for other routers than the "
                        f"{len(linked)} router files beside it; make them again in an empty folder"
                    )
            same = _canonical(acl) == _canonical(expected)
        except (KeyError, TypeError, AttributeError):
            raise CredentialsError(f"{where}: not a router's credentials (access_control)") from None
        if not same:
            subjects = acl.get("subjects")
            given = subjects if isinstance(subjects, list) else []
            made = [s.get("id") for s in given if isinstance(s, dict)]
            theirs = sorted(str(m)[len("agent-"):] for m in made if str(m).startswith("agent-"))
            ours = sorted(neighbours)
            what = "agents" if theirs != ours else "neighbours"
            raise CredentialsError(
                f"--credentials {folder}: made for another topology (its access control names other "
                f"{what} than this network's {len(ours)} agents); make them for this one"
            )
    files = linked or [folder / ROUTER_FILE]
    for m in members(list(neighbours)):
        read_member(folder / f"{m}.json5")
        files.append(folder / f"{m}.json5")
    return loose_files(files + [p for p in folder.iterdir() if p.suffix in (".key", ".pem", ".txt")])


def loose_files(paths: Sequence[Path]) -> list[str]:
    """The names of those of ``paths`` that others (group, world) may read or write."""
    out = []
    for p in paths:
        try:
            mode = os.stat(p).st_mode
        except OSError:
            continue
        if mode & 0o077:
            out.append(f"{p.name} ({mode & 0o777:04o})")
    return out


def loose_warning(where: str, loose: Sequence[str]) -> str | None:
    """The one line that warns about loose permissions (None: there are none)."""
    if not loose:
        return None
    shown = ", ".join(loose[:3]) + (f" and {len(loose) - 3} more" if len(loose) > 3 else "")
    return (f"etswarm: warning: {where}: credentials others may read: {shown}; "
            "chmod 600 them (and 700 their folder)")  # fmt: skip
