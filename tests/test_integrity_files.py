"""Files, folders and recordings that are not what they should be (issue 14): each ends in one
line on stderr and its exit status, in bounded time and memory, with nothing written and nothing
touched.

A table of cases, each made in tmp_path: the command runs in a subprocess under an address-space
limit and a timeout (a named pipe that is opened for a blocking read would hang it, a
decompression bomb would fill it), and the whole of tmp_path (and a victim file beside it) must
be exactly as it was: every path, its kind, mode, size, modification time and content.
Read-only and full file systems are real tmpfs mounts (:mod:`tests.test_integrity_files_support`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import assert_one_line_error
from tests.test_integrity_files_support import RUN, bomb, recording, state, summary, tmpfs

pytestmark = pytest.mark.processes

MEMORY_LIMIT = 1024 * 2**20  # address space (a healthy `inspect` of a large recording needs 500 MB)
TIME_LIMIT_S = 30.0
WRAPPER = (
    "import resource, sys; "
    f"resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_LIMIT}, {MEMORY_LIMIT})); "
    "from etswarm.cli.main import main; sys.exit(main(sys.argv[1:]))"
)

Make = Callable[[Path], list[str]]


@dataclass(frozen=True)
class Case:
    """A bad file or folder: ``make`` builds it in tmp_path and returns the argv."""

    name: str
    make: Make
    expect: str  # a part of the one error line
    status: int = 2
    env: dict[str, str] = field(default_factory=dict)


def snapshot(root: Path) -> dict[str, tuple[Any, ...]]:
    """Every path under ``root`` (itself included, links not followed): kind, mode, size, mtime,
    and the content of regular files and the target of links."""
    out: dict[str, tuple[Any, ...]] = {}
    for path in [root, *root.rglob("*")]:
        st = path.lstat()
        if path.is_symlink():
            body: Any = os.readlink(path)
        elif path.is_file() and st.st_size < 2**20:
            body = path.read_bytes()
        else:
            body = None
        out[str(path.relative_to(root))] = (st.st_mode, st.st_size, st.st_mtime_ns, body)
    return out


def run_bounded(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> tuple[Any, float]:
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-c", WRAPPER, *argv], capture_output=True, text=True, timeout=TIME_LIMIT_S,
        cwd=cwd, env={**os.environ, **(env or {})},
    )  # fmt: skip
    return proc, time.monotonic() - start


# --- builders ------------------------------------------------------------------------------------


def _fifo(tmp: Path, name: str = "pipe") -> Path:
    path = tmp / name
    os.mkfifo(path)
    return path


def _sparse(tmp: Path, name: str, size: int = 2**30) -> Path:
    path = tmp / name
    with path.open("wb") as f:
        f.truncate(size)
    return path


def _credentials(tmp: Path, name: str = "creds", topology: str = "paper-g1", *extra: str) -> Path:
    folder = tmp / name
    argv = ["credentials", topology, "--run-id", "r", "--out", str(folder), *extra]
    proc = subprocess.run(
        [sys.executable, "-m", "etswarm.cli.main", *argv], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return folder


def _replaced(folder: Path, name: str, by: Path) -> Path:
    (folder / name).unlink()
    (folder / name).symlink_to(by)
    return folder


def _agent(credentials: Path | str) -> list[str]:
    return ["agent", "--run-id", "r", "--id", "1", "--connect", "tcp/127.0.0.1:9", "--timeout", "1",
            "--credentials", str(credentials)]  # fmt: skip


def _record(tmp: Path, credentials: Path | str) -> list[str]:
    return ["record", "--run-id", "r", "--connect", "tcp/127.0.0.1:9", "--timeout", "1", "--out",
            str(tmp / "r.mcap"), "--credentials", str(credentials)]  # fmt: skip


def _router(credentials: Path | str) -> list[str]:
    return ["router", "--listen", "tcp/127.0.0.1:0", "--credentials", str(credentials)]


def _run(tmp: Path, *args: str) -> list[str]:
    return ["run", "paper-g1", "--t-end", "0.5", "--out", str(tmp / "o"), *args]


def _secure_run(tmp: Path, folder: Path) -> list[str]:
    return _run(tmp, "--secure", "--credentials", str(folder), "--run-id", "r")


def _plan(tmp: Path, text: str) -> str:
    path = tmp / "plan.yaml"
    path.write_text(text)
    return str(path)


ALL_CRASH_AT_0 = "agents:\n" + "".join(f'  - {{agent: "{a}", crash: 0.0}}\n' for a in "12345")
EXPONENTIAL_1E308 = 'links:\n  - {from: "*", to: "*", delay: {exponential: 1.0e+308}}\n'
PAUSE_1E308 = 'agents:\n  - {agent: "1", pause: [0.1, 1.0e+308]}\n'


def _inspect(**parts: Any) -> Make:
    return lambda tmp: ["inspect", str(recording(tmp / "rec.mcap", **parts))]


def _report(**parts: Any) -> Make:
    return lambda tmp: ["report", str(recording(tmp / "rec.mcap", **parts)), "--out", str(tmp / "fig")]


def _summary_with(**fields: Any) -> dict[str, dict[str, Any]]:
    return {a: summary(**fields) if a == "1" else summary() for a in "12345"}


INITIAL = [(a, state()) for a in "12345"]
REALTIME = {**RUN, "clock": "realtime"}
CRASH_AT_X = {"receiver": "1", "kind": "crash", "sender": None, "seq": 0, "t": "x", "wall": 0.0}
NO_RECEIVER = {"kind": "drop", "sender": "2", "seq": 2, "t": 0.1, "wall": 0.0}
DELAY_BACK = {"receiver": "1", "kind": "delay", "sender": "2", "seq": 2, "t": 0.5, "t_apply": -1.0,
              "wall": 0.0}  # fmt: skip
ROW_OK_YES = {"ok": True, "recorded_broadcasts": 5, "sent_broadcasts": 5,
              "agents": {"1": {"recorded": 1, "sent": 1, "ok": "yes"}}}  # fmt: skip


def _bomb(command: str, **kw: Any) -> Make:
    def make(tmp: Path) -> list[str]:
        path = str(bomb(tmp / "b.mcap", **kw))
        return ["inspect", path] if command == "inspect" else ["report", path, "--out", str(tmp / "fig")]

    return make


def _tls_key_fifo(tmp: Path) -> list[str]:
    folder = _replaced(_credentials(tmp, "tls", "paper-g1", "--tls"), "agent-1.key", _fifo(tmp))
    return _agent(folder / "agent-1.json5")


def _users_fifo(tmp: Path) -> list[str]:
    return _router(_replaced(_credentials(tmp), "users.txt", _fifo(tmp)) / "router.json5")


def _make_credentials(*args: str) -> Make:
    return lambda tmp: ["credentials", "paper-g1", "--run-id", "r", *args, "--out", str(tmp / "c")]


def _router_host(host: str) -> Make:
    return _make_credentials("--tls", "--router-host", host)


def _simulate(*args: str, plan: str | None = None) -> Make:
    def make(tmp: Path) -> list[str]:
        return ["simulate", "paper-g1", *args, *([] if plan is None else ["--faults", _plan(tmp, plan)])]

    return make


def _run_plan(plan: str, *args: str) -> Make:
    return lambda tmp: _run(tmp, *args, "--faults", _plan(tmp, plan))


def _report_into(out: Callable[[Path], Path]) -> Make:
    return lambda tmp: ["report", str(recording(tmp / "rec.mcap", states=INITIAL)), "--out", str(out(tmp))]


def _linked_folder(tmp: Path) -> Path:
    """A link to another folder, which holds a file of its own."""
    (tmp / "elsewhere").mkdir()
    (tmp / "elsewhere" / "summary.json").write_text("{}\n")
    (tmp / "link").symlink_to(tmp / "elsewhere")
    return tmp / "link"


def _linked_recording(tmp: Path) -> Path:
    """A folder whose recording.mcap is a link to a file elsewhere."""
    (tmp / "out").mkdir()
    (tmp / "victim.mcap").write_bytes(b"keep me")
    (tmp / "out" / "recording.mcap").symlink_to(tmp / "victim.mcap")
    return tmp / "out"


def _linked_file(tmp: Path) -> Path:
    (tmp / "victim").write_bytes(b"keep me")
    (tmp / "r.mcap").symlink_to(tmp / "victim")
    return tmp / "r.mcap"


def _previous_run(tmp: Path) -> Path:
    """A good run's folder: a summary and a recording."""
    out = tmp / "good"
    recording(out / "recording.mcap", states=INITIAL)
    (out / "summary.json").write_text(json.dumps({"run_id": "good"}) + "\n")
    return out


def _with_run_id(tmp: Path, command: str, run_id: str) -> list[str]:
    if command == "run":
        return ["run", "paper-g1", "--run-id", run_id]  # no --out: out/RUN in the current folder
    if command == "credentials":
        return ["credentials", "paper-g1", "--run-id", run_id, "--out", str(tmp / "c")]
    if command == "agent":
        return ["agent", "--run-id", run_id, "--id", "1", "--connect", "tcp/127.0.0.1:9", "--timeout", "1"]
    return ["record", "--run-id", run_id, "--connect", "tcp/127.0.0.1:9", "--timeout", "1", "--out",
            str(tmp / "r.mcap")]  # fmt: skip


RUN_IDS = [
    ("at", "@", "run id '@' starts with '@'"),
    ("at-x", "@x", "verbatim chunk"),
    ("10k", "r" * 10_000, "10000 characters, over the limit of 64"),
    ("dot-dot", "..", "run id '..' names a folder"),
]
HOSTS = [
    ("empty", "", "--router-host '': empty"),
    ("star", "*", "--router-host '*': not a host name"),
    ("space", "a b", "'a b': not a host name"),
    ("newline", "\n", "not a host name"),
    ("10k-characters", "a" * 10_000, "10000 characters, over the limit of 253"),
    ("999.1.1.1", "999.1.1.1", "'999.1.1.1': not an IP address"),
]

CASES = [
    # recordings: decompression bombs, bounded before anything is decompressed
    Case("inspect-8-chunks-of-256-MiB-of-messages", _bomb("inspect"),
         "more than 1000000 messages, over the limit for a recording (set ETSWARM_MAX_MESSAGES"),
    Case("inspect-8-chunks-of-256-MiB-of-64-KiB-messages",
         _bomb("inspect", kind="rejected", payload=b" " * 65536),
         "more than 1 GiB decompressed, over the limit for a recording (set ETSWARM_MAX_RECORDING_BYTES"),
    Case("report-8-chunks-of-256-MiB", _bomb("report"), "ETSWARM_MAX_MESSAGES"),
    Case("inspect-a-chunk-of-300-MiB", _bomb("inspect", size=300 << 20, chunks=1),
         "a chunk of 300 MiB, over the limit of 256 MiB for one chunk"),
    Case("inspect-over-a-lowered-message-limit", _inspect(states=INITIAL), "more than 3 messages",
         env={"ETSWARM_MAX_MESSAGES": "3"}),
    Case("inspect-a-bad-message-limit", _inspect(states=INITIAL), "ETSWARM_MAX_MESSAGES='many'",
         env={"ETSWARM_MAX_MESSAGES": "many"}),
    # recordings: summaries and fault records of the wrong type, validated like the wire
    Case("inspect-summary-broadcasts-many",
         _inspect(states=INITIAL, summaries=_summary_with(broadcasts="many")),
         "agent/1/summary is not a SummaryMsg: broadcasts"),
    Case("report-summary-broadcasts-many",
         _report(states=INITIAL, summaries=_summary_with(broadcasts="many")),
         "not a SummaryMsg: broadcasts"),
    Case("inspect-summary-links-a-list", _inspect(states=INITIAL, summaries=_summary_with(links=[1, 2])),
         "not a SummaryMsg: links"),
    Case("report-summary-lateness-slow",
         _report(run=REALTIME, states=INITIAL, summaries=_summary_with(lateness="slow")),
         "not a SummaryMsg: lateness"),
    Case("inspect-summary-applied-not-triples",
         _inspect(states=INITIAL, summaries=_summary_with(applied=[["2", 1]])),
         "not a SummaryMsg: applied"),
    Case("inspect-crash-at-x", _inspect(states=INITIAL, faults=[CRASH_AT_X]), "records is not a FaultMsg: t"),
    Case("report-crash-at-x", _report(states=INITIAL, faults=[CRASH_AT_X]), "records is not a FaultMsg: t"),
    Case("report-fault-without-receiver", _report(states=INITIAL, faults=[NO_RECEIVER]), "names no receiver"),
    Case("report-delay-applied-before-sent", _report(states=INITIAL, faults=[DELAY_BACK]),
         "applied before it was sent"),
    Case("report-max-silence-slow", _report(run={**RUN, "max_silence": "slow"}, states=INITIAL),
         "'max_silence' is not a positive number or null"),
    Case("inspect-verification-row-ok-yes", _inspect(states=INITIAL, verification=ROW_OK_YES),
         "verification metadata: agents.1.ok"),
    Case("inspect-a-fifo", lambda t: ["inspect", str(_fifo(t, "r.mcap"))], "not a file"),
    Case("inspect-dev-zero", lambda t: ["inspect", "/dev/zero"], "not a file"),
    # credentials files: only regular files, bounded before reading
    Case("agent-credentials-dev-zero", lambda t: _agent("/dev/zero"), "/dev/zero: not a regular file"),
    Case("record-credentials-dev-zero", lambda t: _record(t, "/dev/zero"), "not a regular file (a character"),
    Case("router-credentials-dev-zero", lambda t: _router("/dev/zero"), "not a regular file"),
    Case("run-credentials-router-json5-dev-zero",
         lambda t: _secure_run(t, _replaced(_credentials(t), "router.json5", Path("/dev/zero"))),
         "router.json5: not a regular file (a character device)"),
    Case("run-credentials-member-dev-zero",
         lambda t: _secure_run(t, _replaced(_credentials(t), "agent-3.json5", Path("/dev/zero"))),
         "agent-3.json5: not a regular file"),
    Case("agent-credentials-fifo", lambda t: _agent(_fifo(t)), "not a regular file (a named pipe, a FIFO)"),
    Case("router-credentials-fifo", lambda t: _router(_fifo(t, "router.json5")), "a named pipe"),
    Case("router-users-txt-fifo", _users_fifo, "users.txt: not a regular file"),
    Case("agent-tls-key-fifo", _tls_key_fifo, "agent-1.key: not a regular file"),
    Case("agent-credentials-sparse-1-GB", lambda t: _agent(_sparse(t, "c.json5")),
         "larger than 1 MiB (1 GiB)"),
    Case("router-credentials-sparse-1-GB", lambda t: _router(_sparse(t, "router.json5")),
         "larger than 64 MiB"),
    Case("simulate-faults-fifo", lambda t: ["simulate", "paper-g1", "--faults", str(_fifo(t))],
         "not a regular file (a named pipe, a FIFO); not a fault plan"),
    Case("run-faults-fifo", lambda t: _run(t, "--faults", str(_fifo(t))), "not a fault plan"),
    Case("simulate-faults-dev-zero", _simulate("--faults", "/dev/zero"),
         "not a regular file (a character device)"),
    Case("simulate-faults-sparse-1-GB",
         lambda t: ["simulate", "paper-g1", "--faults", str(_sparse(t, "f.yaml"))],
         "larger than 1 MiB (1 GiB); not a fault plan"),
    # credentials bound to their topology and run id
    Case("run-with-credentials-of-random-5", lambda t: _secure_run(t, _credentials(t, topology="random-5")),
         "made for another topology"),
    Case("run-with-credentials-of-another-run-id",
         lambda t: _run(t, "--secure", "--credentials", str(_credentials(t)), "--run-id", "other"),
         "made for another run id than 'other'"),
    # credentials: what goes into the certificate and the files
    *(Case(f"router-host-{name}", _router_host(host), needle) for name, host, needle in HOSTS),
    Case("router-host-without-tls", _make_credentials("--router-host", "h"), "only a --tls run's router"),
    Case("mount-relative", _make_credentials("--mount", "rel/dir"),
         "--mount 'rel/dir': not an absolute path"),
    Case("credentials-out-a-link", lambda t: ["credentials", "paper-g1", "--run-id", "r", "--out",
                                              str(_linked_folder(t))], "is a symbolic link"),
    # run ids
    *(Case(f"{cmd}-run-id-{name}", lambda t, c=cmd, r=rid: _with_run_id(t, c, r), needle)
      for cmd in ("run", "credentials", "agent", "record") for name, rid, needle in RUN_IDS),
    Case("run-run-id-dot", lambda t: ["run", "paper-g1", "--run-id", "."], "run id '.' names a folder"),
    # endpoints, speeds, delays, crashes, pauses
    Case("run-listen-udp-port-0", lambda t: _run(t, "--listen", "udp/127.0.0.1:0"), "give a port"),
    Case("run-speed-1e-300", lambda t: _run(t, "--clock", "realtime", "--speed", "1e-300"),
         "wall time (t_end 0.5 / speed), over the limit of 86400 s (set ETSWARM_MAX_WALL_SECONDS"),
    Case("simulate-exponential-1e308", _simulate(plan=EXPONENTIAL_1E308),
         "links[0].delay.exponential: 1e+308 s is over the limit of 1e+09 s"),
    Case("run-exponential-1e308", _run_plan(EXPONENTIAL_1E308), "1e+09 s"),
    Case("simulate-delay-1e308", _simulate("--delay", "1e308"), "--delay: 1e+308 s"),
    Case("simulate-every-agent-crashes-at-0", _simulate(plan=ALL_CRASH_AT_0),
         "agents[4].crash: every agent crashes"),
    Case("run-every-agent-crashes-at-0", _run_plan(ALL_CRASH_AT_0), "every agent crashes"),
    Case("run-pause-1e308-s", _run_plan(PAUSE_1E308, "--clock", "realtime"),
         "agents[0].pause[1]: duration 1e+308 is longer than the run"),
    # output folders
    Case("simulate-out-a-link", lambda t: ["simulate", "paper-g1", "--out", str(_linked_folder(t))],
         "is a symbolic link (give the folder itself"),
    Case("run-out-a-link", lambda t: ["run", "paper-g1", "--out", str(_linked_folder(t))],
         "is a symbolic link"),
    Case("report-out-a-link", _report_into(_linked_folder), "is a symbolic link"),
    Case("simulate-recording-mcap-a-link",
         lambda t: ["simulate", "paper-g1", "--out", str(_linked_recording(t))],
         "already holds a run (recording.mcap)"),
    Case("run-recording-mcap-a-link", lambda t: _run(t, "--out", str(_linked_recording(t))),
         "already holds a run (recording.mcap); give a new folder, or --force"),
    Case("run-into-a-previous-run", lambda t: _run(t, "--out", str(_previous_run(t))),
         "already holds a run (summary.json, recording.mcap"),
    Case("simulate-into-a-previous-run", lambda t: ["simulate", "paper-g1", "--out", str(_previous_run(t))],
         "already holds a run"),
    Case("record-out-a-link", lambda t: ["record", "--run-id", "r", "--connect", "tcp/127.0.0.1:9", "--out",
                                         str(_linked_file(t))], "is a symbolic link"),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_a_bad_file_or_folder_is_one_line_in_bounds_and_touches_nothing(case: Case, tmp_path: Path) -> None:
    """One `etswarm: error:` line naming the item, its exit status, no traceback, within the time
    and memory limits, and tmp_path exactly as it was (the command ran in it)."""
    work = tmp_path / "work"
    work.mkdir()
    argv = case.make(work)
    before = snapshot(tmp_path)
    proc, seconds = run_bounded(argv, work, case.env)
    assert_one_line_error(proc, case.expect, status=case.status)
    assert seconds < TIME_LIMIT_S
    assert snapshot(tmp_path) == before


def test_the_table_covers_the_issue(tmp_path: Path) -> None:
    assert len({c.name for c in CASES}) == len(CASES) >= 70


# --- read-only and full file systems ------------------------------------------------------------


def _ro_cases(ro: Path, rec: Path) -> list[tuple[list[str], str]]:
    return [
        (["simulate", "paper-g1", "--out", str(ro / "x")], "--out"),
        (["simulate", "paper-g1", "--out", str(ro)], "--out"),
        (["run", "paper-g1", "--out", str(ro / "x")], "--out"),
        (["report", str(rec), "--out", str(ro / "fig")], "--out"),
        (["generate", "--agents", "5", "--out", str(ro / "g.yaml")], "g.yaml"),
        (["credentials", "paper-g1", "--run-id", "r", "--out", str(ro / "c")], "cannot write"),
        (["record", "--run-id", "r", "--connect", "tcp/127.0.0.1:9", "--out", str(ro / "r.mcap")], "--out"),
    ]


def test_a_read_only_output_folder_is_one_line_and_nothing_starts(tmp_path: Path) -> None:
    """A real read-only tmpfs as --out of run, simulate, report, generate, credentials and record:
    one line naming the folder and "Read-only file system", exit 2, at once (no process started)."""
    rec = recording(tmp_path / "rec.mcap", states=INITIAL)
    with tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        for argv, where in _ro_cases(ro, rec):
            proc, seconds = run_bounded(argv, tmp_path)
            line = assert_one_line_error(proc, where)
            assert "Read-only file system" in line and seconds < 15, (argv, line)
            assert list(ro.iterdir()) == []


def test_a_full_disk_leaves_no_output_at_all(tmp_path: Path) -> None:
    """simulate and report onto a 64 KiB tmpfs: "No space left on device", exit 2, and the file
    system as empty as it was (no summary.json, no events.jsonl, no partial PNG, no folder).
    simulate prints its summary before it draws (issue 16): that, and only that, may be on stdout."""
    rec = recording(tmp_path / "rec.mcap", states=INITIAL)
    with tmpfs(tmp_path / "full", "size=64k") as full:
        for argv in (["simulate", "paper-g1", "--out", str(full / "x")],
                     ["simulate", "paper-g1", "--out", str(full)],
                     ["report", str(rec), "--out", str(full / "fig")],
                     ["generate", "--agents", "400", "--out", str(full / "g.yaml")]):  # fmt: skip
            proc, _ = run_bounded(argv, tmp_path)
            if argv[0] == "simulate" and proc.stdout:
                assert proc.stdout.startswith("paper-g1 on the exact clock to t = 6\n"), proc.stdout
                assert "wrote" not in proc.stdout, proc.stdout
                proc.stdout = ""
            line = assert_one_line_error(proc, "No space left on device")
            assert list(full.iterdir()) == [], (argv, line, list(full.iterdir()))


# --- what happens instead ------------------------------------------------------------------------


def test_credentials_never_follow_a_link_when_writing_secrets(tmp_path: Path) -> None:
    """users.txt (and a member's file) as links to a victim: replaced by regular 0600 files, the
    victim untouched (content and mode)."""
    victim = tmp_path / "victim"
    victim.write_text("keep me\n")
    victim.chmod(0o644)
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "users.txt").symlink_to(victim)
    (folder / "agent-1.json5").symlink_to(victim)
    for extra in ([], ["--tls"]):
        argv = ["credentials", "paper-g1", "--run-id", "r", "--out", str(folder), *extra]
        proc = run_bounded(argv, tmp_path)[0]
        assert proc.returncode == 0, proc.stderr
    assert victim.read_text() == "keep me\n" and victim.stat().st_mode & 0o777 == 0o644
    for f in folder.iterdir():
        assert not f.is_symlink() and f.stat().st_mode & 0o777 == 0o600, f
    assert not [f for f in folder.iterdir() if f.name.startswith(".")]  # no temporary file left


def test_loose_credentials_are_one_warning_line(tmp_path: Path) -> None:
    """A member's file copied with 0644: one warning line naming it, then the member goes on (here
    to its own error: no router at port 9)."""
    folder = _credentials(tmp_path)
    (folder / "agent-1.json5").chmod(0o644)
    proc = run_bounded(_agent(folder / "agent-1.json5"), tmp_path)[0]
    warning, error = proc.stderr.splitlines()
    assert warning.startswith("etswarm: warning: --credentials") and "agent-1.json5 (0644)" in warning
    assert error.startswith("etswarm: error:") and "cannot reach a router" in error


def test_a_recording_whose_verification_lies_is_flagged(tmp_path: Path) -> None:
    """Metadata saying 479 broadcasts recorded and verified over 5 recorded state messages:
    inspect prints both and ends with one line and exit status 1; --json says it too."""
    lie = {"ok": True, "recorded_broadcasts": 479, "sent_broadcasts": 479}
    path = recording(tmp_path / "rec.mcap", states=INITIAL, summaries={a: summary() for a in "12345"},
                     verification=lie)  # fmt: skip
    proc = run_bounded(["inspect", str(path)], tmp_path)[0]
    assert proc.returncode == 1
    assert "broadcasts: 5" in proc.stdout and "DISAGREES with the messages" in proc.stdout
    assert proc.stderr.count("\n") == 1 and "recorded_broadcasts 479 in the metadata, 5 in the messages" in (
        proc.stderr
    )
    info = json.loads(run_bounded(["inspect", str(path), "--json"], tmp_path)[0].stdout)
    assert not info["verification_agrees"] and info["recount"]["recorded_broadcasts"] == 5
    assert info["recount"]["ok"]  # the messages verify: 1 sent, 1 recorded each
    honest = recording(tmp_path / "ok.mcap", states=INITIAL, summaries={a: summary() for a in "12345"},
                       verification={**lie, "recorded_broadcasts": 5, "sent_broadcasts": 5})  # fmt: skip
    proc = run_bounded(["inspect", str(honest)], tmp_path)[0]
    assert proc.returncode == 0 and "as the messages give" in proc.stdout and proc.stderr == ""


@pytest.mark.parametrize("argv", [["check", "random-300", "--json"], ["inspect", "{rec}", "--json"]])
def test_a_closed_pipe_ends_quietly(argv: list[str], tmp_path: Path) -> None:
    """`etswarm ... --json | head -c 1`: no BrokenPipeError traceback, nothing on stderr, 141."""
    rec = recording(tmp_path / "rec.mcap", states=INITIAL * 1, many_topics=3000)
    args = [a.replace("{rec}", str(rec)) for a in argv]
    proc = subprocess.Popen([sys.executable, "-m", "etswarm.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(1) == b"{"
    proc.stdout.close()
    err = proc.stderr.read()
    proc.stderr.close()
    assert proc.wait(timeout=60) == 141 and err == b"", err


def test_a_folder_holding_a_run_is_replaced_whole_with_force(tmp_path: Path) -> None:
    """simulate --force into a run's folder: the old run's files are gone (its recording, its
    logs), the new ones are there, and a link at recording.mcap is removed, not followed."""
    out = _previous_run(tmp_path)
    (out / "logs").mkdir()
    (out / "logs" / "agent-1.log").write_text("old\n")
    (out / "recording.mcap").unlink()
    (tmp_path / "victim").write_text("keep me\n")
    (out / "recording.mcap").symlink_to(tmp_path / "victim")
    proc = run_bounded(["simulate", "paper-g1", "--t-end", "0.5", "--out", str(out), "--force"], tmp_path)[0]
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "events.jsonl", "inputs.png", "summary.json", "trajectories.png", "triggers.png"]  # fmt: skip
    assert json.loads((out / "summary.json").read_text())["clock"] == "exact"
    assert (tmp_path / "victim").read_text() == "keep me\n"


def test_generate_replaces_a_link_instead_of_following_it(tmp_path: Path) -> None:
    """generate --out LINK: the link is replaced by the new file; its target is untouched."""
    (tmp_path / "victim").write_text("keep me\n")
    (tmp_path / "g.yaml").symlink_to(tmp_path / "victim")
    proc = run_bounded(["generate", "--agents", "5", "--out", str(tmp_path / "g.yaml")], tmp_path)[0]
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "victim").read_text() == "keep me\n"
    assert not (tmp_path / "g.yaml").is_symlink() and "agents:" in (tmp_path / "g.yaml").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.yaml", "victim"]  # no temporary file
