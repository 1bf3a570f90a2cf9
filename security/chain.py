"""Linked routers of a secure run: mutual TLS between routers, the members' rules on each.

A run over several routers (``etswarm router --connect``, a chain or any tree of them) is secure
only over TLS. With a user and password zenoh authenticates only the side that opens a link, so
the router that opens one finds no subject for its upstream in its access control and drops
everything from it; a zenoh id would match, but ids are not authenticated. Over mutual TLS both
sides of a link authenticate: the side that connects knows the other by the *server*
certificate's common name, the side that listens by the *client* certificate's (zenoh's
``zenoh-link-tls``). So with ``etswarm credentials --tls --routers K`` every router gets its own
certificate of the run CA, common name ``router-<n>`` (n = 1..K), which it presents both when it
listens and when it connects, and the same access control: the members' least-privilege rules
of :func:`etswarm.security.credentials.access_control`, unchanged (a member is held to them whichever
router it joins), and one more subject, the K routers' common names, whose policy lets them pass
everything of the run (``etswarm/<run>/**``, every message, both ways). A member holds no
router's key, so it cannot pass as one.

Files: ``router-<n>.json5`` (its TLS files and the access control), ``router-<n>.pem``,
``router-<n>.key``; no ``router.json5`` (that is a single router's file, which cannot link).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

from etswarm.bus.data import at, list_at
from etswarm.bus.keys import RunKeys

if TYPE_CHECKING:
    from etswarm.bus.session import Credentials

MAX_ROUTERS = 100  # a certificate and an access control file each; a chain is a handful
ROUTERS_SUBJECT = "routers"  # never a member's id: those are coordinator, recorder, agent-<id>
ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
]
_LINKED_FILE = re.compile(r"router-([1-9][0-9]*)\.json5")  # fullmatch


def router_name(n: int) -> str:
    """The common name of linked router ``n`` (1-based): ``router-<n>``."""
    return f"router-{n}"


def router_names(count: int) -> list[str]:
    return [router_name(n) for n in range(1, count + 1)]


def add_routers(acl: Credentials, run_id: str, names: list[str]) -> Credentials:
    """A copy of ``acl`` (the members' rules) that also lets the routers ``names`` pass everything
    of the run, both ways."""
    rule = {
        "id": "routers-pass",
        "messages": list(ALL_MESSAGES),
        "flows": ["ingress", "egress"],
        "permission": "allow",
        "key_exprs": [RunKeys(run_id).everything],
    }
    return {
        **acl,
        "rules": [*list_at(acl, "rules"), rule],
        "subjects": [*list_at(acl, "subjects"), {"id": ROUTERS_SUBJECT, "cert_common_names": list(names)}],
        "policies": [
            *list_at(acl, "policies"),
            {"id": ROUTERS_SUBJECT, "rules": [rule["id"]], "subjects": [ROUTERS_SUBJECT]},
        ],
    }


def linked_names(acl: Credentials) -> list[str]:
    """The routers an access control lets through (none: a single router's)."""
    for subject in list_at(acl, "subjects"):
        if isinstance(subject, dict) and subject.get("id") == ROUTERS_SUBJECT:
            names = subject.get("cert_common_names")
            return [str(n) for n in names] if isinstance(names, list) else []
    return []


def linked_router_tls(folder: Path, name: str) -> Credentials:
    """A linked router's TLS section: its one certificate on both sides of its links, mutual."""
    key, cert = str(folder / f"{name}.key"), str(folder / f"{name}.pem")
    return {
        "root_ca_certificate": str(folder / "ca.pem"),
        "listen_private_key": key,
        "listen_certificate": cert,
        "connect_private_key": key,
        "connect_certificate": cert,
        "enable_mtls": True,
    }


def linked_files(folder: Path) -> list[Path]:
    """The folder's ``router-<n>.json5``, n = 1..K without a gap (K = 0: none); a gap, or a
    router file beside them, is a CredentialsError naming it."""
    from etswarm.security.errors import CredentialsError

    try:
        found = {int(m.group(1)) for p in folder.iterdir() if (m := _LINKED_FILE.fullmatch(p.name))}
    except OSError:
        return []
    if not found:
        return []
    missing = sorted(set(range(1, max(found) + 1)) - found)
    if missing:
        gap = router_name(missing[0])
        raise CredentialsError(f"{folder}: {gap}.json5 is missing (beside router-{max(found)}.json5)")
    if (folder / "router.json5").exists():
        raise CredentialsError(
            f"{folder}: holds both router.json5 and router-1.json5: two runs' credentials in one folder; "
            "make them again in an empty one"
        )
    return [folder / f"{router_name(n)}.json5" for n in range(1, max(found) + 1)]


def run_router_file(folder: Path) -> Path:
    """The file of the router an ``etswarm run`` embeds: a single router's, or linked router 1
    (the others link to it)."""
    return (linked_files(folder) or [folder / "router.json5"])[0]


def can_link(doc: Credentials) -> bool:
    """Whether a router's credentials can link to another router: TLS with a connecting side."""
    try:
        tls = at(doc, "transport", "link", "tls")
    except KeyError:
        return False
    return isinstance(tls, dict) and isinstance(tls.get("connect_certificate"), str)
