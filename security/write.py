"""Writing a run's credentials folder (:mod:`etswarm.security.credentials` says what is in it).

Secrets are never written through a link: every file is first written under a fresh name
(``O_CREAT | O_EXCL | O_NOFOLLOW``, mode 0600 from the start) and then renamed over its final
name, which replaces a symbolic link there instead of following it; the folder itself must not
be a link. All files are written before any is renamed into place, so a failure (a full disk)
leaves no new file behind, and a folder made for them is removed again.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Mapping, Sequence
from pathlib import Path

from etswarm.bus.files import refuse_unless_file
from etswarm.security.credentials import ROUTER_FILE, USERS_FILE, access_control, members
from etswarm.security.errors import CredentialsError


def _write_new(folder: Path, name: str, data: bytes) -> Path:
    """``data`` in a fresh file of ``folder`` (mode 0600, never an existing file or a link)."""
    path = folder / f".{name}.{secrets.token_hex(6)}.tmp"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o600)
            f.write(data)
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return path


def write_private_files(out: Path, files: Mapping[str, bytes]) -> None:
    """Every file of ``files`` (name -> bytes) in ``out`` with mode 0600, all or none: a device,
    FIFO, socket or folder at any of the names is a ValueError before anything is written."""
    for name in files:
        refuse_unless_file(out / name, f"--out {out}: {name}")
    staged: dict[str, Path] = {}
    try:
        for name, data in files.items():
            staged[name] = _write_new(out, name, data)
        for name, tmp in staged.items():
            os.replace(tmp, out / name)
    finally:
        for tmp in staged.values():
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)


def write_credentials(
    out: Path,
    run_id: str,
    neighbours: Mapping[str, Sequence[str]],
    tls: bool = False,
    router_hosts: Sequence[str] = ("127.0.0.1", "localhost"),
    mount: Path | None = None,
    linked: Sequence[Sequence[str]] | None = None,
) -> Path:
    """Make a run's credentials folder; ``neighbours``: agent -> its neighbours.

    With ``tls`` every member is a certificate of a run CA (:mod:`etswarm.security.tls`) instead of a user
    and password, and the access control names members by their certificates' common names;
    ``router_hosts`` are the names and addresses the members reach the router by. ``mount``
    is where the members will find these files, if not here (a container's ``/run/secrets``).
    ``linked`` (with ``tls`` only): linked routers instead of one, each given by its hosts
    (:mod:`etswarm.security.chain`: ``router-<n>.json5``, ``.pem`` and ``.key`` for each).
    """
    if out.is_symlink():
        raise CredentialsError(f"{out}: is a symbolic link; credentials are never written through one")
    if linked is not None and not tls:
        raise CredentialsError("linked routers need TLS: a user and password authenticate one side of a link")
    everyone = members(list(neighbours))
    made = [p for p in (out, *out.parents) if not os.path.lexists(p)]
    try:
        out.mkdir(parents=True, exist_ok=True, mode=0o700)
        os.chmod(out, 0o700)  # not a link: checked above
        folder = mount if mount is not None else out.resolve()
        files = _documents(run_id, neighbours, everyone, folder, tls, router_hosts, linked)
        write_private_files(out, files)
    except OSError as exc:
        for p in made:  # only folders this call made, and only if still empty
            with contextlib.suppress(OSError):
                p.rmdir()
        raise CredentialsError(f"{out}: cannot write the credentials ({exc.strerror or exc})") from None
    return out


def _documents(
    run_id: str, neighbours: Mapping[str, Sequence[str]], everyone: list[str], folder: Path, tls: bool,
    router_hosts: Sequence[str], linked: Sequence[Sequence[str]] | None,
) -> dict[str, bytes]:  # fmt: skip
    """Every file of the folder, by name: the router's (or each linked router's), each member's,
    and the passwords or the certificates and keys."""
    acl = access_control(run_id, neighbours, "cert_common_names" if tls else "usernames")
    files: dict[str, bytes] = {}
    if tls:
        from etswarm.security.tls import certificates

        ca = str(folder / "ca.pem")
        router_tls = {
            "root_ca_certificate": ca,
            "listen_private_key": str(folder / "router.key"),
            "listen_certificate": str(folder / "router.pem"),
            "enable_mtls": True,
        }
        if linked is not None:
            from etswarm.security.chain import add_routers, linked_router_tls, router_names

            names = router_names(len(linked))
            files.update(certificates(everyone, (), dict(zip(names, linked, strict=True))))
            acl = add_routers(acl, run_id, names)
            for name in names:
                doc = {"transport": {"link": {"tls": linked_router_tls(folder, name)}}, "access_control": acl}
                files[f"{name}.json5"] = (json.dumps(doc, indent=2) + "\n").encode()
        else:
            files.update(certificates(everyone, router_hosts))
        router: dict[str, object] = {"transport": {"link": {"tls": router_tls}}, "access_control": acl}
        fragments: dict[str, object] = {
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
        files[USERS_FILE] = "".join(f"{m}:{pw}\n" for m, pw in passwords.items()).encode()
        usrpwd = {"dictionary_file": str(folder / USERS_FILE)}
        router = {"transport": {"auth": {"usrpwd": usrpwd}}, "access_control": acl}
        fragments = {
            m: {"transport": {"auth": {"usrpwd": {"user": m, "password": pw}}}} for m, pw in passwords.items()
        }
    if linked is None:
        files[ROUTER_FILE] = (json.dumps(router, indent=2) + "\n").encode()
    for m, fragment in fragments.items():
        files[f"{m}.json5"] = (json.dumps(fragment, indent=2) + "\n").encode()
    return files
