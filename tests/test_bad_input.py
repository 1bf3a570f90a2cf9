"""Bad input of every kind ends in one line on stderr and exit status 2, in bounded time and memory.

A table of cases, each a bad file or argument made in tmp_path: the command must exit 2 with
exactly one stderr line starting ``etswarm: error:`` naming the item (and the limit), print no
traceback, write nothing, and (for the cases that cost time or memory when mishandled) finish
in a subprocess under an address-space limit and a timeout.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etswarm.cli.main import main
from tests.helpers import assert_one_line_error, dump, main_error, paper_doc

pytestmark = pytest.mark.processes

MEMORY_LIMIT = 768 * 2**20  # address space of a heavy case (a healthy `check` needs 300 MB)
TIME_LIMIT_S = 30.0
# Run the CLI under an address-space limit: a case that builds gigabytes fails with MemoryError.
WRAPPER = (
    "import resource, sys; "
    f"resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_LIMIT}, {MEMORY_LIMIT})); "
    "from etswarm.cli.main import main; sys.exit(main(sys.argv[1:]))"
)

Make = Callable[[Path], list[str]]


@dataclass(frozen=True)
class Case:
    """A bad input: ``make`` writes its files in tmp_path and returns the argv."""

    name: str
    make: Make
    expect: str  # a part of the error line
    heavy: bool = False  # run as a subprocess under the memory and time limits
    env: dict[str, str] = field(default_factory=dict)


# --- builders ------------------------------------------------------------------------------------


def _file(tmp: Path, text: str | bytes, name: str = "t.yaml") -> str:
    path = tmp / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return str(path)


def _check(text: str | bytes) -> Make:
    return lambda tmp: ["check", _file(tmp, text)]


def _mutated(mutate: Callable[[dict[str, Any]], object], leader: bool = False) -> Make:
    def make(tmp: Path) -> list[str]:
        doc = paper_doc(leader)
        mutate(doc)
        return ["check", _file(tmp, dump(doc))]

    return make


def _renamed(new: str) -> Make:
    """paper-g1 with agent 3 renamed ``new`` everywhere."""

    def mutate(doc: dict[str, Any]) -> None:
        doc["agents"] = [new if a == "3" else a for a in doc["agents"]]
        for e in doc["edges"]:
            e["between"] = [new if a == "3" else a for a in e["between"]]

    return _mutated(mutate)


def _scale_weight(value: float) -> Callable[[dict[str, Any]], object]:
    return lambda d: d["edges"][0].update(weight=[[value, 0, 0], [0, 1, 0], [0, 0, 1]])


def _sparse(tmp: Path, name: str, size: int) -> str:
    path = tmp / name
    with path.open("wb") as f:
        f.truncate(size)
    return str(path)


def _anchors(tmp: Path) -> list[str]:
    """12 KB whose aliases expand to 100 edges of 1000 x 1000 weights."""
    row = "[" + ",".join(["1"] * 1000) + "]"
    lines = [
        "name: x",
        "dimension: 1000",
        "agents: ['1', '2']",
        f"r: &r {row}",
        "m: &m [" + ",".join(["*r"] * 1000) + "]",
        "edges: [" + ",".join(["{between: ['1', '2'], weight: *m}"] * 100) + "]",
        "protocol: {saturation: 0.5, rho: 0.9, delta: 1.0, beta: 1.0, theta: 0.5, psi0: 0.5}",
        "horizon: 1",
    ]
    return ["check", _file(tmp, "\n".join(lines) + "\n")]


def _laughs(tmp: Path) -> list[str]:
    """The billion laughs: ten levels of ten aliases each."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]" for k in range(1, 10)]
    return ["check", _file(tmp, "\n".join(lines) + "\n")]


def _alias_depth(tmp: Path) -> list[str]:
    """Each anchor nests the previous one 20 levels down: shallow in the text, deep expanded."""
    lines = ["a0: &a0 [1]"]
    lines += [f"a{k}: &a{k} " + "[" * 20 + f"*a{k - 1}" + "]" * 20 for k in range(1, 5)]
    return ["check", _file(tmp, "\n".join(lines) + "\n")]


def _semi_definite_chain(tmp: Path) -> list[str]:
    """1400 agents in a path of rank-one weights: Assumption 1 needs a 4200 x 4200 spectrum."""
    doc = paper_doc()
    n = 1400
    doc["agents"] = [str(k) for k in range(n)]
    doc["edges"] = [
        {"between": [str(k), str(k + 1)], "weight": [[1, 0, 0], [0, 0, 0], [0, 0, 0]]} for k in range(n - 1)
    ]
    return ["check", _file(tmp, dump(doc))]


def _x0(content: str | bytes, *extra: str) -> Make:
    return lambda tmp: ["simulate", "paper-g1", "--x0", _file(tmp, content, "x0.json"), *extra]


def _x0_rows(literal: object) -> str:
    """An x0 file whose first entry of every agent is ``literal``, written as it stands."""
    return "{" + ", ".join(f'"{k}": [{literal}, 0, 0]' for k in range(1, 6)) + "}"


def _generate(*args: str) -> Make:
    return lambda tmp: ["generate", *args, "--out", str(tmp / "g.yaml")]


# --- recordings ----------------------------------------------------------------------------------


def _run_document(t_end: float = 1.0) -> dict[str, Any]:
    from etswarm.coordinator.launch import make_run_document
    from etswarm.topology.initial import initial_states
    from etswarm.topology.load import load_document, load_topology

    t = load_topology("paper-g1")
    document, _ = load_document("paper-g1")
    return make_run_document("r", document, t, initial_states(t, 0), t_end)


def _state(seq: int = 1, x_hat: list[float] | None = None) -> dict[str, Any]:
    return {"seq": seq, "t": 0.0, "x_hat": x_hat or [0.1, 0.2, 0.3], "wall": 0.0}


def _recording(
    run: dict[str, Any] | None = None,
    *,
    raw_run: dict[str, str] | None = None,
    verification: dict[str, str] | None = None,
    states: list[tuple[str, dict[str, Any]]] | None = None,
    raw_message: tuple[str, bytes] | None = None,
    command: str = "inspect",
) -> Make:
    """A recording written by the recorder's writer, with the given (bad) parts."""

    def make(tmp: Path) -> list[str]:
        from etswarm.recorder.mcap_io import RUN_METADATA, VERIFICATION_METADATA, RecordingWriter

        path = tmp / "rec.mcap"
        writer = RecordingWriter(path)
        if raw_run is not None:
            writer.metadata(RUN_METADATA, raw_run)
        elif run is not None:
            writer.metadata(RUN_METADATA, {k: json.dumps(v) for k, v in run.items()})
        for k, (agent, msg) in enumerate(states or [], start=1):
            writer.add(f"/agent/{agent}/state", "state", msg, k, k, k)
        if raw_message is not None:
            topic, data = raw_message
            writer.add(topic, "state", _state(), 1, 1, 1)  # registers the channel
            channel = writer._channels[topic]
            writer._writer.add_message(channel_id=channel, log_time=2, data=data, publish_time=2, sequence=2)
        if verification is not None:
            writer.metadata(VERIFICATION_METADATA, verification)
        writer.close()
        if command == "report":
            return ["report", str(path), "--out", str(tmp / "fig")]
        return ["inspect", str(path)]

    return make


def _cut_recording(tmp: Path) -> list[str]:
    """A recording cut inside its run description (what a crash at the start leaves)."""
    _recording(_run_document())(tmp)
    path = tmp / "rec.mcap"
    path.write_bytes(path.read_bytes()[:200])
    return ["inspect", str(path)]


def _everywhere_initial() -> list[tuple[str, dict[str, Any]]]:
    return [(a, _state()) for a in "12345"]


RUN = _run_document()
PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8

CASES = [
    # topology files: nesting, size, aliases
    Case(
        "deep-flow-nesting", _check("[" * 100_000 + "]" * 100_000), "nested more than 32 levels", heavy=True
    ),
    Case(
        "deep-block-nesting", _check("a:\n" + "".join("  " * k + "- \n" for k in range(1, 40))), "32 levels"
    ),
    Case("deep-mapping-nesting", _check("{a: " * 40 + "1" + "}" * 40), "nested more than 32 levels"),
    Case("deep-through-aliases", _alias_depth, "nested more than 32 levels"),
    Case("file-over-16-mib", lambda tmp: ["check", _sparse(tmp, "big.yaml", 24 * 2**20)], "24.0 MiB", True),
    Case(
        "file-over-the-set-limit",
        _mutated(lambda d: None),
        "ETSWARM_MAX_FILE_BYTES",
        env={"ETSWARM_MAX_FILE_BYTES": "100"},
    ),
    Case("two-million-values", _check("a: [" + "1," * 2_000_000 + "1]"), "1000000 values", heavy=True),
    Case("aliases-to-100-edges-of-1000x1000", _anchors, "ETSWARM_MAX_VALUES", heavy=True),
    Case("billion-laughs", _laughs, "values, aliases expanded", heavy=True),
    Case("int-of-5000-digits", _check("dimension: " + "1" * 5000), "4300 digits"),
    Case(
        "impossible-date", _check(dump(paper_doc()).replace("horizon: 6.0", "horizon: 2001-13-45")), "month"
    ),
    Case("not-utf8", _check(b"name: \xff\xfe\n"), "cannot read"),
    Case("empty-file", _check(""), "expected a mapping"),
    Case("top-level-list", _check("[1, 2]"), "expected a mapping"),
    Case("unknown-alias", _check("a: *nowhere"), "not valid YAML"),
    Case("python-tag", _check("a: !!python/object:os.system {}"), "not valid YAML"),
    # magnitudes
    Case("weight-1e308", _mutated(_scale_weight(1e308)), "magnitude 1e+308 is over the limit 1e+40"),
    Case("weight-minus-1e300", _mutated(_scale_weight(-1e300)), "edge 1-2: weight entry"),
    Case("weight-1e41", _mutated(_scale_weight(1e41)), "over the limit 1e+40"),
    Case("weight-400-digit-int", _mutated(_scale_weight(10**400)), "edges.0.weight.0.0"),
    Case("input-1e300", _mutated(lambda d: d["inputs"].update(w1=[1e300, 0, 0]), leader=True), "input w1"),
    Case(
        "saturation-1e300", _mutated(lambda d: d["protocol"].update(saturation=1e300)), "protocol.saturation"
    ),
    Case("override-psi0-1e300", lambda tmp: ["check", "paper-g1", "--psi0", "1e300"], "protocol.psi0"),
    Case("override-theta-1e41", lambda tmp: ["check", "paper-g1", "--theta", "1e41"], "protocol.theta"),
    Case("override-beta-inf", lambda tmp: ["check", "paper-g1", "--beta", "inf"], "protocol.beta"),
    # sizes
    Case(
        "dimension-1000",
        _mutated(lambda d: d.update(dimension=1000)),
        "dimension 1000 is over the limit of 64",
    ),
    Case("dimension-10-to-the-12", _mutated(lambda d: d.update(dimension=10**12)), "over the limit of 64"),
    Case(
        "agents-20000",
        _mutated(lambda d: d.update(agents=[str(k) for k in range(20_000)])),
        "20000 agents, over the limit of 10000",
    ),
    Case(
        "agents-over-the-set-limit",
        lambda tmp: ["check", "random-5"],
        "ETSWARM_MAX_AGENTS",
        env={"ETSWARM_MAX_AGENTS": "4"},
    ),
    Case(
        "bad-limit-variable",
        lambda tmp: ["check", "random-5"],
        "ETSWARM_MAX_AGENTS='lots'",
        env={"ETSWARM_MAX_AGENTS": "lots"},
    ),
    Case("random-99999999999", lambda tmp: ["check", "random-99999999999"], "over the limit of 10000", True),
    Case("random-30-digits", lambda tmp: ["check", "random-" + "1" * 30], "more than 10^20 agents"),
    Case("random-5000-digits", lambda tmp: ["check", "random-" + "1" * 5000], "agents, over the limit"),
    Case("random-seed-30-digits", lambda tmp: ["check", "random-5-" + "1" * 30], "2^64 - 1"),
    Case("random-1", lambda tmp: ["check", "random-1"], "at least 2 agents"),
    Case("dense-spectrum-too-large", _semi_definite_chain, "limited to n d = 4096"),
    # agent ids
    Case("id-with-slash", _renamed("a/b"), "agent id 'a/b' cannot be used in a key expression"),
    Case("id-star", _renamed("*"), "agent id '*'"),
    Case("id-double-star", _renamed("**"), "agent id '**'"),
    Case("id-dollar", _renamed("$"), "agent id '$'"),
    Case("id-empty", _renamed(""), "agent id ''"),
    Case("id-with-space", _renamed("a b"), "agent id 'a b'"),
    Case("id-question-mark", _renamed("a?b"), "agent id 'a?b'"),
    Case("id-non-ascii", _renamed("ä"), "agent id 'ä'"),
    # horizon
    Case(
        "t-end-1e308",
        lambda tmp: ["simulate", "paper-g1", "--t-end", "1e308"],
        "over the limit of 1000 s",
        heavy=True,
    ),
    Case("t-end-1001", lambda tmp: ["simulate", "paper-g1", "--t-end", "1001"], "ETSWARM_MAX_HORIZON"),
    # the event budget (a run past it is exit 1: tests/test_laws_cli.py)
    Case(
        "events-budget-zero",
        lambda tmp: ["simulate", "paper-g1", "--max-events", "0"],
        "--max-events: must be an integer from 1",
    ),
    # the law (every parameter at its boundary: tests/test_law_params.py)
    Case("law-unknown", lambda tmp: ["simulate", "paper-g1", "--law", "fast"], "unknown law 'fast'"),
    Case(
        "law-grid-finer-than-the-floats",
        lambda tmp: ["simulate", "paper-g1", "--law", "petc:h=1e-300"],
        "more than 10^12 grid instants",
    ),
    Case("t-end-nan", lambda tmp: ["simulate", "paper-g1", "--t-end", "nan"], "horizon"),
    Case("t-end-inf", lambda tmp: ["simulate", "paper-g1", "--t-end", "inf"], "horizon must be finite"),
    Case("horizon-in-file-1e308", _mutated(lambda d: d.update(horizon=1e308)), "horizon 1e+308 s"),
    Case(
        "horizon-over-the-set-limit",
        lambda tmp: ["check", "paper-g1"],
        "horizon 6 s is over the limit of 5",
        env={"ETSWARM_MAX_HORIZON": "5"},
    ),
    # arguments
    Case("x0-seed-minus-1", lambda tmp: ["simulate", "paper-g1", "--x0-seed", "-1"], "argument --x0-seed"),
    Case("x0-seed-2-to-the-64", lambda tmp: ["simulate", "paper-g1", "--x0-seed", str(2**64)], "2^64 - 1"),
    Case("x0-seed-word", lambda tmp: ["simulate", "paper-g1", "--x0-seed", "zero"], "argument --x0-seed"),
    Case("generate-seed-minus-1", _generate("--agents", "5", "--seed", "-1"), "argument --seed"),
    Case("generate-degree-nan", _generate("--agents", "5", "--degree", "nan"), "argument --degree"),
    Case("generate-degree-minus-3", _generate("--agents", "5", "--degree", "-3"), "finite number >= 0"),
    Case("generate-degree-inf", _generate("--agents", "5", "--degree", "inf"), "argument --degree"),
    Case("generate-agents-1", _generate("--agents", "1"), "from 2 to 10000"),
    Case("generate-agents-huge", _generate("--agents", "99999999999"), "ETSWARM_MAX_AGENTS"),
    Case("generate-dimension-0", _generate("--agents", "5", "--dimension", "0"), "from 1 to 64"),
    Case("generate-dimension-65", _generate("--agents", "5", "--dimension", "65"), "from 1 to 64"),
    Case(
        "generate-too-many-values", _generate("--agents", "10000", "--degree", "1000"), "ETSWARM_MAX_VALUES"
    ),
    Case(
        "run-step-timeout-minus-1", lambda tmp: ["run", "paper-g1", "--step-timeout", "-1"], "--step-timeout"
    ),
    Case("run-step-timeout-nan", lambda tmp: ["run", "paper-g1", "--step-timeout", "nan"], "--step-timeout"),
    Case("run-step-timeout-1e308", lambda tmp: ["run", "paper-g1", "--step-timeout", "1e308"], "(0, 1e+06]"),
    Case(
        "agent-timeout-0",
        lambda tmp: ["agent", "--run", "r", "--id", "1", "--connect", "tcp/x:1", "--timeout", "0"],
        "argument --timeout",
    ),
    Case(
        "record-timeout-minus-5",
        lambda tmp: [
            "record",
            "--run",
            "r",
            "--connect",
            "tcp/x:1",
            "--out",
            str(tmp / "r.mcap"),
            "--timeout",
            "-5",
        ],
        "--timeout",
    ),
    # --x0 files
    Case("x0-400-digit-int", _x0(_x0_rows(10**400)), "magnitude at most 1e+40"),
    Case("x0-5000-digit-int", _x0(_x0_rows("1" * 5000)), "4300 digits"),
    Case("x0-1e300", _x0(_x0_rows(1e300), "--json"), "agent '1' needs 3 finite numbers"),
    Case("x0-1e308", _x0(_x0_rows(1e308)), "magnitude at most 1e+40"),
    Case("x0-1e400-is-inf", _x0(_x0_rows("1e400")), "agent '1' needs 3 finite numbers"),
    Case("x0-nan", _x0(_x0_rows("NaN"), "--json"), "finite numbers"),
    Case("x0-minus-infinity", _x0(_x0_rows("-Infinity")), "finite numbers"),
    Case("x0-bool", _x0(_x0_rows("true")), "finite numbers"),
    Case("x0-deep-nesting", _x0("[" * 100_000 + "]" * 100_000), "nested too deeply"),
    Case(
        "x0-over-16-mib",
        lambda tmp: ["simulate", "paper-g1", "--x0", _sparse(tmp, "x0.json", 24 * 2**20)],
        "24.0 MiB, over the limit",
        heavy=True,
    ),
    Case("x0-directory", lambda tmp: ["simulate", "paper-g1", "--x0", str(tmp)], "cannot read"),
    Case("x0-missing", lambda tmp: ["simulate", "paper-g1", "--x0", str(tmp / "no.json")], "cannot read"),
    # --out of generate
    Case(
        "generate-into-missing-folder",
        lambda tmp: ["generate", "--agents", "5", "--out", str(tmp / "no" / "g.yaml")],
        "cannot write",
    ),
    Case(
        "generate-onto-a-directory",
        lambda tmp: ["generate", "--agents", "5", "--out", str(tmp)],
        "is a directory",
    ),
    # recordings
    Case("inspect-empty-file", lambda tmp: ["inspect", _file(tmp, b"", "e.mcap")], "not an MCAP file"),
    Case(
        "inspect-random-bytes", lambda tmp: ["inspect", _file(tmp, os.urandom(4096), "r.mcap")], "MCAP magic"
    ),
    Case("inspect-png", lambda tmp: ["inspect", _file(tmp, PNG, "p.mcap")], "not an MCAP file"),
    Case("report-png", lambda tmp: ["report", _file(tmp, PNG, "p.mcap"), "--out", str(tmp / "f")], "MCAP"),
    Case(
        "inspect-magic-only", lambda tmp: ["inspect", _file(tmp, b"\x89MCAP0\r\n", "m.mcap")], "etswarm.run"
    ),
    Case("inspect-mcap-without-run", _recording(None), "no etswarm.run metadata"),
    Case("inspect-cut-in-run-description", _cut_recording, "no etswarm.run metadata"),
    Case("inspect-topology-is-a-list", _recording({**RUN, "topology": [1, 2]}), "'topology' is a list"),
    Case("report-topology-is-a-list", _recording({**RUN, "topology": [1]}, command="report"), "not a map"),
    Case("inspect-agents-is-a-map", _recording({**RUN, "agents": {"1": 1}}), "'agents' is a map, not a list"),
    Case("inspect-t-end-a-string", _recording({**RUN, "t_end": "1"}), "'t_end' is a string, not a number"),
    Case(
        "inspect-run-without-t-end",
        _recording({k: v for k, v in RUN.items() if k != "t_end"}),
        "'t_end' is missing",
    ),
    Case("inspect-run-not-json", _recording(raw_run={"t_end": "{nope"}), "'t_end' is not JSON"),
    Case("inspect-run-id-not-a-key", _recording({**RUN, "run_id": "a/b"}), "'run_id' is not a run id"),
    Case("inspect-verification-a-list", _recording(RUN, verification={"ok": "[1]"}), "verification"),
    Case(
        "inspect-message-not-json",
        _recording(RUN, raw_message=("/agent/1/state", b"{x")),
        "not JSON",
    ),
    Case("inspect-state-missing-fields", _recording(RUN, states=[("1", {"seq": 1})]), "not a StateMsg"),
    Case(
        "inspect-state-topic-not-an-agent",
        _recording(RUN, raw_message=("etswarm/r/state", b"{}")),
        "is not an agent's topic",
    ),
    Case(
        "report-x-hat-of-1-entry",
        _recording(RUN, states=[("1", _state(x_hat=[1.0]))], command="report"),
        "1 entries, not 3",
    ),
    Case(
        "report-t-end-1e308",
        _recording({**RUN, "t_end": 1e308}, states=_everywhere_initial(), command="report"),
        "t_end 1e+308 s",
    ),
    Case("report-a-directory", lambda tmp: ["report", str(tmp), "--out", str(tmp / "f")], "not a file"),
]


def _files(tmp: Path) -> set[Path]:
    return set(tmp.rglob("*"))


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_exit_2(
    case: Case, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Exit 2, one `etswarm: error:` line naming the item, no traceback, nothing written, in bounds."""
    argv = case.make(tmp_path)
    before = _files(tmp_path)
    capsys.readouterr()
    if case.heavy:
        env = {**os.environ, **case.env}
        proc = subprocess.run(
            [sys.executable, "-c", WRAPPER, *argv],
            capture_output=True,
            text=True,
            timeout=TIME_LIMIT_S,
            env=env,
            cwd=tmp_path,
        )
        assert_one_line_error(proc, case.expect)
    else:
        for key, value in case.env.items():
            monkeypatch.setenv(key, value)
        main_error(capsys, argv, case.expect)
    assert _files(tmp_path) == before  # nothing half-written, no temp file left behind


def test_the_table_covers_sixty_distinct_bad_inputs(tmp_path: Path) -> None:
    """The corpus holds at least sixty distinct bad inputs: no two cases make the same input (the
    argv, the bytes of every file it writes, its environment), each names what it expects."""
    seen: dict[tuple[object, ...], str] = {}
    for k, case in enumerate(CASES):
        tmp = tmp_path / str(k)
        tmp.mkdir()
        argv = tuple(a.replace(str(tmp), "{tmp}") for a in case.make(tmp))
        files = tuple(
            sorted((str(p.relative_to(tmp)), hashlib.sha256(p.read_bytes()).hexdigest())
                   for p in tmp.rglob("*") if p.is_file())
        )  # fmt: skip
        key = (argv, files, tuple(sorted(case.env.items())))
        assert key not in seen, f"{case.name} makes the same input as {seen[key]}"
        seen[key] = case.name
        assert case.expect.strip(), case.name
    assert len(seen) == len({c.name for c in CASES}) == len(CASES) >= 60


def _full_recording(path: Path) -> None:
    """A recording of paper-g1 to t = 1 in small chunks, flushed every 25 broadcasts."""
    from etswarm.coordinator.simulate import simulate
    from etswarm.recorder.mcap_io import RUN_METADATA, VERIFICATION_METADATA, RecordingWriter
    from etswarm.topology.initial import initial_states
    from etswarm.topology.load import load_topology

    t = load_topology("paper-g1")
    result = simulate(t, initial_states(t, 0), 1.0)
    writer = RecordingWriter(path, chunk_size=2048)
    writer.metadata(RUN_METADATA, {k: json.dumps(v) for k, v in RUN.items()})
    for k, b in enumerate(result.broadcasts, start=1):
        msg = {"seq": b.seq, "t": b.t, "x_hat": list(b.x_hat), "wall": 0.0}
        writer.add(f"/agent/{b.agent}/state", "state", msg, k, k, b.seq)
        if k % 7 == 0:
            start = {"kind": "start", "t_end": 1.0, "wall": 0.0}
            writer.add("/coordinator/control", "control", start, k, k, 0)
        if k % 25 == 0:
            writer.flush()
    n = str(len(result.broadcasts))
    writer.metadata(VERIFICATION_METADATA, {"ok": "true", "recorded_broadcasts": n, "sent_broadcasts": n})
    writer.close()


def test_a_recording_cut_at_any_byte_reads_a_prefix_or_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Cut at any byte, a recording reads a prefix of its messages, or (cut in its run metadata) exits 2."""
    from etswarm.recorder.mcap_io import RecordingError, read_recording

    full_path = tmp_path / "full.mcap"
    _full_recording(full_path)
    full = read_recording(full_path)
    data = full_path.read_bytes()
    assert not full.truncated and len(full.states) > 50
    cut_path = tmp_path / "cut.mcap"
    readable: list[int] = []
    refused: list[int] = []
    counts: list[int] = []
    for cut in sorted({*range(0, len(data), 11), *range(len(data) - 40, len(data))}):
        cut_path.write_bytes(data[:cut])
        try:
            rec = read_recording(cut_path)
        except RecordingError:  # inside the magic
            assert cut < 8
            refused.append(cut)
            continue
        if not rec.run:
            refused.append(cut)
            continue
        readable.append(cut)
        assert rec.states == full.states[: len(rec.states)]
        assert rec.truncated or cut >= len(data) - 8  # cut inside the closing magic: footer read
        counts.append(len(rec.states))
    assert max(refused) < min(readable) < 2048  # refused only inside the header and run description
    assert counts == sorted(counts) and counts[-1] == len(full.states)
    for cut in (refused[-1], readable[0], readable[len(readable) // 2]):
        cut_path.write_bytes(data[:cut])
        code = main(["inspect", str(cut_path), "--json"])
        out, err = capsys.readouterr()
        assert code == (0 if cut in readable else 2)
        if code == 2:
            assert_one_line_error((out, err), "no etswarm.run metadata")
        else:
            assert json.loads(out)["truncated"]


def test_values_at_the_magnitude_limit_give_a_finite_summary(tmp_path: Path) -> None:
    """x0 entries of 1e40 (the limit) run to a summary of finite numbers: no NaN in --json."""
    path = tmp_path / "x0.json"
    path.write_text(json.dumps({str(k): [1e40, -1e40, 0.5] for k in range(1, 6)}))
    proc = subprocess.run(
        [sys.executable, "-c", WRAPPER, "simulate", "paper-g1", "--x0", str(path), "--t-end", "1", "--json"],
        capture_output=True,
        text=True,
        timeout=TIME_LIMIT_S,
    )
    assert proc.returncode == 0, proc.stderr

    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} in the summary")

    summary = json.loads(proc.stdout, parse_constant=refuse)
    # The error by hand from the final states: max_i ||sigma_i x_i - mean_j sigma_j x_j||.
    sign, final = summary["bipartition"], summary["final_state"]
    gauged = np.array([[sign[a] * v for v in final[a]] for a in summary["agents"]])
    expected = float(np.max(np.linalg.norm(gauged - gauged.mean(axis=0), axis=1)))
    assert np.isfinite(gauged).all() and summary["consensus_error"] == pytest.approx(expected, rel=1e-12)
    assert summary["consensus_error"] > 1e30  # states of 1e40 move by at most D t = 0.5: far from consensus


def test_a_raised_limit_is_honoured(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """ETSWARM_MAX_HORIZON raises the horizon limit: a 1500 s file checks once it is set."""
    doc = paper_doc()
    doc["horizon"] = 1500.0
    path = tmp_path / "long.yaml"
    path.write_text(dump(doc))
    main_error(capsys, ["check", str(path)], "horizon")
    monkeypatch.setenv("ETSWARM_MAX_HORIZON", "2000")
    assert main(["check", str(path), "--json"]) == 0
