"""How a member's process shell joins a run: its ids checked, its credentials read, SIGTERM
turned into an exit that closes the session."""

from __future__ import annotations

import sys
from pathlib import Path

from etswarm.bus.options import error_line
from etswarm.bus.session import RouterUnreachable, connect_bus, exit_on_sigterm
from etswarm.bus.transport import ZenohBus
from etswarm.security.credentials import loose_files, loose_warning, read_member
from etswarm.security.errors import CredentialsError
from etswarm.security.ids import check_agent_id, check_run_id


def join_as(
    who: str, connect: str, timeout_s: float, ids: dict[str, str], credentials: Path | None = None
) -> ZenohBus | None:
    """The start of a process shell: check the ids that go into keys, exit on SIGTERM, join.

    Returns the bus, or None after a one-line error on stderr (the shell then exits 2).
    ``credentials``: the path of the member's credentials file (:mod:`etswarm.security.credentials`).
    """
    try:
        for what, value in ids.items():
            (check_run_id if what == "run id" else check_agent_id)(value, what)
        doc = None if credentials is None else read_member(credentials)
    except (ValueError, CredentialsError) as exc:
        print(error_line(exc), file=sys.stderr)
        return None
    if credentials is not None:
        line = loose_warning(f"--credentials {credentials}", loose_files([credentials]))
        if line is not None:
            print(line, file=sys.stderr)
    exit_on_sigterm()
    try:
        return connect_bus(connect, timeout_s, doc)
    except RouterUnreachable as exc:
        print(error_line(f"{who}:", exc), file=sys.stderr)
        return None
