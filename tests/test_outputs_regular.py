"""Nothing the project writes replaces a device, a FIFO or a socket: each output path that holds
one (or a folder where a file goes) is refused in one line (exit 2) before anything is written,
and stays what it was (a link is replaced, never followed: tests/test_integrity_files.py). The
devices are made with mknod (the machine and CI run as root) as copies of /dev/null, so a test
that failed would only have written into nothing."""

from __future__ import annotations

import os
import socket
import stat
from collections.abc import Callable
from pathlib import Path

import pytest

from etswarm.bus.files import not_a_file
from etswarm.coordinator.processes import ProcessGroup
from tests.helpers import main_error

pytestmark = pytest.mark.pure


def _device(path: Path) -> Path:
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # /dev/null's numbers
    return path


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _socket(path: Path) -> Path:
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
    return path


MAKERS: dict[str, Callable[[Path], Path]] = {"device": _device, "fifo": _fifo, "socket": _socket}
KIND = {"device": "a character device", "fifo": "a named pipe (FIFO)", "socket": "a socket"}


@pytest.mark.parametrize("kind", list(MAKERS))
def test_not_a_file_names_what_stands_at_a_path(kind: str, tmp_path: Path) -> None:
    """Each kind is named, and a folder; nothing there, a regular file or a link is None."""
    assert not_a_file(MAKERS[kind](tmp_path / "x")) == KIND[kind]
    assert not_a_file(tmp_path) == "a directory"
    assert not_a_file(tmp_path / "absent") is None
    (tmp_path / "f").write_text("")
    (tmp_path / "link").symlink_to(tmp_path / "x")
    assert not_a_file(tmp_path / "f") is None and not_a_file(tmp_path / "link") is None


def _still(path: Path, kind: str) -> bool:
    return not_a_file(path) == KIND[kind]


@pytest.mark.parametrize("kind", ["device", "fifo", "socket"])
def test_generate_out_onto_a_device_fifo_or_socket_is_refused(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`generate --out /dev/null-like` used to rename a regular file over the device (exit 0)."""
    target = MAKERS[kind](tmp_path / "net.yaml")
    main_error(capsys, ["generate", "--agents", "5", "--out", str(target)], KIND[kind])
    assert _still(target, kind)


def test_credentials_compose_onto_a_device_is_refused_before_any_credentials(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`credentials --compose DEVICE`: refused, and no credentials folder written either."""
    target = _device(tmp_path / "compose.yml")
    argv = ["credentials", "paper-g1", "--run-id", "r1", "--out", str(tmp_path / "creds")]
    main_error(capsys, [*argv, "--compose", str(target)], "a character device")
    assert _still(target, "device") and not (tmp_path / "creds").exists()


def test_a_fifo_among_the_credentials_files_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A FIFO at router.json5 of a credentials folder: refused, left a FIFO, nothing written."""
    creds = tmp_path / "creds"
    creds.mkdir()
    target = _fifo(creds / "router.json5")
    main_error(capsys, ["credentials", "paper-g1", "--run-id", "r1", "--out", str(creds)], "FIFO")
    assert _still(target, "fifo") and [p.name for p in creds.iterdir()] == ["router.json5"]


@pytest.mark.parametrize("kind", ["device", "fifo", "socket"])
def test_simulate_force_never_removes_a_device_fifo_or_socket(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--force removes a previous run's files; a device, FIFO or socket at a run file's name is
    no run file: refused, and left as it was."""
    target = MAKERS[kind](tmp_path / "summary.json")
    argv = ["simulate", "paper-g1", "--t-end", "0.5", "--out", str(tmp_path), "--force"]
    main_error(capsys, argv, KIND[kind])
    assert _still(target, kind) and not (tmp_path / "events.jsonl").exists()


def test_report_out_with_a_device_at_a_figures_name_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`report --out DIR` with a device at trajectories.png: refused before the recording is read."""
    recording = tmp_path / "r.mcap"
    recording.write_bytes(b"not read")
    (tmp_path / "figs").mkdir()
    figs = tmp_path / "figs"
    target = _device(figs / "trajectories.png")
    main_error(capsys, ["report", str(recording), "--out", str(figs)], "a character device")
    assert _still(target, "device") and [p.name for p in figs.iterdir()] == ["trajectories.png"]


@pytest.mark.parametrize("kind", ["device", "fifo"])
def test_record_out_onto_a_device_or_fifo_is_refused_before_joining(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`record --out FIFO` is refused before any session opens (the router given is nobody)."""
    target = MAKERS[kind](tmp_path / "r.mcap")
    argv = ["record", "--run-id", "r1", "--connect", "tcp/127.0.0.1:9", "--timeout", "1"]
    main_error(capsys, [*argv, "--out", str(target)], KIND[kind])
    assert _still(target, kind)


def test_a_process_log_onto_a_device_is_refused(tmp_path: Path) -> None:
    """A process group never opens a device (or a FIFO, which would block) at a log's name."""
    _device(tmp_path / "agent-1.log")
    group = ProcessGroup(tmp_path)
    with pytest.raises(ValueError, match=r"agent-1\.log: is a character device"):
        group.start("agent-1", ["true"])
    assert group.procs == {}


def test_a_group_with_a_device_at_an_agents_log_starts_nothing(tmp_path: Path) -> None:
    """`etswarm agents --logs DIR` with a device at agent-2.log: one line, no agent started."""
    from etswarm.coordinator.group import _start_and_supervise

    _device(tmp_path / "agent-2.log")
    lines: list[str] = []
    status = _start_and_supervise("r1", "tcp/127.0.0.1:9", 1.0, ["1", "2"], tmp_path, None, 50, lines.append)
    assert status == 2
    assert not (tmp_path / "agent-1.log").exists() and lines == []
