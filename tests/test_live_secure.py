"""The live view is a member like the others (issue 29, class 2): foxglove-sdk's server
authenticates no client, so a secure run is never served, whoever asks: `live --credentials`
(a member's file never turns into a reader of the whole run), a run whose description says it is
secure, and `run --live --secure`; the view binds 127.0.0.1 unless told otherwise."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers import main_error

pytestmark = pytest.mark.pure


def test_live_with_a_members_credentials_is_refused_before_joining(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It used to join the secure run and serve every state on a WebSocket that asks nobody."""
    member = tmp_path / "agent-1.json5"
    member.write_text("{}")
    argv = ["live", "--run-id", "r1", "--connect", "tcp/127.0.0.1:9", "--timeout", "1"]
    line = main_error(capsys, [*argv, "--credentials", str(member)], "does not serve a secure run")
    assert "authenticates no client" in line


@pytest.mark.parametrize("flag", ["--secure", "--tls"])
def test_run_live_on_a_secure_run_says_why_it_is_refused(
    flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    main_error(capsys, ["run", "paper-g1", "--live", flag], "authenticates no client")


def test_the_view_binds_loopback_unless_told() -> None:
    import argparse

    from etswarm.recorder.live_server import add_live_options

    p = argparse.ArgumentParser()
    add_live_options(p)
    assert p.parse_args(["--run-id", "r", "--connect", "tcp/127.0.0.1:7447"]).host == "127.0.0.1"
