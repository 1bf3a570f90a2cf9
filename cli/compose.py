"""`etswarm credentials ... --compose FILE`: the secure compose file of any topology
(:mod:`etswarm.security.compose` writes its text), with the paths in it relative to the file."""

from __future__ import annotations

import argparse
import contextlib
import os
import secrets
import shlex
from collections.abc import Sequence
from pathlib import Path

from etswarm.bus.files import not_a_file
from etswarm.cli.options import UsageError
from etswarm.security.compose import MOUNT, compose_file, service_name_problem


def _relative(path: Path, base: Path) -> str:
    """``path`` as the compose file at ``base`` names it: ``./x`` or ``../x`` (compose resolves
    relative paths against the file's folder)."""
    rel = os.path.relpath(path.resolve(), base.resolve())
    return rel if rel.startswith("..") else f"./{rel}"


def compose_text(args: argparse.Namespace, agents: Sequence[str]) -> str:
    """The compose file for ``args`` (checked: one-line UsageError), before anything is written."""
    from etswarm.topology.load import is_builtin

    where = f"--compose {args.compose}"
    if args.mount is not None and str(args.mount) != MOUNT:
        raise UsageError(f"--mount {args.mount}: a compose file's services find their secrets in {MOUNT}")
    if args.compose.is_dir():
        raise UsageError(f"{where}: is a folder (give the compose file's name)")
    kind = not_a_file(args.compose)
    if kind is not None:
        raise UsageError(f"{where}: is {kind}, not a regular file; nothing was written")
    if not args.compose.parent.is_dir():
        raise UsageError(f"{where}: no such folder {args.compose.parent}")
    for a in agents:
        problem = service_name_problem(a)
        if problem is not None:
            raise UsageError(f"{where}: {problem}")
    base = args.compose.parent
    secrets_dir = _relative(args.out, base)
    topology, mounted = args.topology, None
    shown_topology = args.topology
    if not is_builtin(args.topology):
        shown_topology = _relative(Path(args.topology), base)
        mounted, topology = shown_topology, f"/topologies/{Path(args.topology).name}"
    command = ["etswarm", "credentials", shown_topology, "--run-id", args.run_id]
    command += ["--tls"] if args.tls else []
    command += [a for h in args.router_host or [] for a in ("--router-host", h)]
    command += ["--out", secrets_dir, "--compose", args.compose.name]
    line = shlex.join(command)
    return compose_file(
        topology, agents, args.run_id, args.tls, secrets_dir, line, args.compose.name, mounted
    )


def write_compose(path: Path, text: str) -> None:
    """``text`` at ``path``, replacing the file (never writing through a link) or leaving it as it was."""
    write_file(path, text, "--compose")


def write_file(path: Path, text: str, option: str) -> None:
    """``text`` at ``path`` (given as ``option``), replacing the file, never through a link."""
    kind = not_a_file(path)
    if kind is not None:
        raise UsageError(f"{option} {path}: is {kind}, not a regular file; nothing was written")
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise UsageError(f"{option} {path}: cannot write ({exc.strerror or exc})") from None
