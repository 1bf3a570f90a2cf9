"""Every number that reaches a wait, a sleep or a size is bounded, and every endpoint is parsed
before it is used: refused up front in one line naming the option (exit 2), before any session
opens or anything is written (these would have raised OverflowError in ``time.sleep``, a
26-line traceback after the run, ``round(inf)``, or retried a bad port for ever)."""

from __future__ import annotations

from pathlib import Path

import pytest

from etswarm.bus.options import check_endpoint
from etswarm.coordinator.group import group_main
from tests.helpers import main_error

pytestmark = pytest.mark.pure
JOIN = ["--run-id", "r1", "--connect", "tcp/127.0.0.1:9", "--timeout", "1"]


@pytest.mark.parametrize("rate", ["1e-10", "0", "-1", "inf", "nan", "1e300"])
def test_agents_rate_is_bounded(rate: str, capsys: pytest.CaptureFixture[str]) -> None:
    """`agents --rate 1e-10` used to kill agent 1 with OverflowError in time.sleep."""
    main_error(capsys, ["agents", "--ids", "1,2", *JOIN, "--rate", rate], "--rate")


@pytest.mark.parametrize("count", ["0", "-3", "100000000"])
def test_agents_count_is_bounded(count: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A count is at least 1 and at most the agent limit."""
    main_error(capsys, ["agents", "--count", count, *JOIN], "--count")


LIVE = [("--linger", "1e10"), ("--linger", "inf"), ("--linger", "nan"), ("--linger", "-1"),
        ("--port", "70000"), ("--max-wait", "inf")]  # fmt: skip


@pytest.mark.parametrize(("option", "value"), LIVE)
def test_live_numbers_are_bounded(option: str, value: str, capsys: pytest.CaptureFixture[str]) -> None:
    """`live --linger 1e10` (or inf) served the run, then ended in a traceback."""
    main_error(capsys, ["live", *JOIN, option, value], option)


@pytest.mark.parametrize("degree", ["1e308", "inf", "nan", "-1", "2e6"])
def test_generate_degree_is_bounded(degree: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`generate --degree 1e308` raised in round(inf)."""
    out = tmp_path / "g.yaml"
    main_error(capsys, ["generate", "--agents", "5", "--degree", degree, "--out", str(out)], "--degree")
    assert not out.exists()


@pytest.mark.parametrize(
    "endpoint",
    ["garbage", "tcp/127.0.0.1:notaport", "tcp/256.1.1.1:7447", "tcp/127.0.0.1:70000", "tcp/127.0.0.1",
     "tcp/:7447", "tcp/127.0.0.1:7447\n", "nope/127.0.0.1:7447", "tcp/a b:7447", ""],
)  # fmt: skip
def test_a_bad_endpoint_is_refused_naming_its_option(endpoint: str) -> None:
    """Parsed before use: protocol, host (an address or a host name) and port 1..65535."""
    with pytest.raises(ValueError, match="--connect"):
        check_endpoint("--connect", endpoint)


@pytest.mark.parametrize(
    "endpoint",
    ["tcp/127.0.0.1:7447", "tls/router.example:7447", "tcp/[::1]:7447", "tcp/localhost:1#iface=lo",
     "udp/10.0.0.1:7447", "quic/h:1"],
)  # fmt: skip
def test_good_endpoints_pass_as_they_are(endpoint: str) -> None:
    assert check_endpoint("--connect", endpoint) == endpoint


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["agent", "--id", "1", "--run-id", "r1", "--connect", "tcp/127.0.0.1:notaport"], "--connect"),
        (["record", "--run-id", "r1", "--connect", "garbage", "--out", "{tmp}/r.mcap"], "--connect"),
        (["live", "--run-id", "r1", "--connect", "tcp/256.1.1.1:7447"], "--connect"),
        (["agents", "--ids", "1", "--run-id", "r1", "--connect", "tcp/h:0"], "--connect"),
        (["run", "paper-g1", "--connect", "tcp/127.0.0.1:x", "--out", "{tmp}/o"], "--connect"),
        (["run", "paper-g1", "--listen", "garbage", "--out", "{tmp}/o"], "--listen"),
    ],
)
def test_every_command_parses_its_endpoints_first(
    argv: list[str], option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad endpoint is one line naming its option, before any session is opened."""
    main_error(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], option)


@pytest.mark.parametrize(("spec", "needle"), [("1,,2", "empty item"), ("1,1", "named twice"), ("", "empty")])
def test_a_secure_groups_id_list_is_checked_as_listed(
    spec: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --credentials the ids are taken as listed: an empty item or an id twice is refused
    (it was 'no agent-.json5', or silently one agent)."""
    for a in ("1", "2"):
        (tmp_path / f"agent-{a}.json5").write_text("{}")
    assert group_main("r1", "tcp/127.0.0.1:9", 1.0, spec, tmp_path / "logs", credentials=tmp_path) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "agent-.json5" not in err
    assert not (tmp_path / "logs").exists()
