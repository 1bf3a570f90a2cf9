"""A law's parameters: every one at its boundary is taken and one float past it is refused, with
one line and exit 2, from ``--law`` and from a topology's ``law:`` section; the law is named in
``check``, every summary and the text output."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from etswarm.topology.laws import MAX_VALUE, LawError, law_from_document, law_text, parse_law
from etswarm.topology.limits import MAX_MAGNITUDE
from tests.helpers import dump, main_error, main_json, paper_doc

pytestmark = pytest.mark.pure

TINY = math.nextafter(0.0, 1.0)  # 5e-324: the first float past 0
ABOVE = math.nextafter(1e40, math.inf)  # the first float past the magnitude limit

# (spec, taken) at each parameter's boundary and one float past it (paper-g1: horizon 6)
BOUNDARIES = [
    ("threshold:c0=0,c1=0.5,alpha=1", True, "c0"),
    (f"threshold:c0={-TINY!r},c1=0.5,alpha=1", False, "c0"),
    ("threshold:c0=0.5,c1=0,alpha=1", True, "c1"),
    (f"threshold:c0=0.5,c1={-TINY!r},alpha=1", False, "c1"),
    (f"threshold:c0=0,c1={TINY!r},alpha=1", True, "c0 + c1"),  # c0 + c1 > 0 at its least
    ("threshold:c0=0,c1=0,alpha=1", False, "c0 + c1"),
    (f"threshold:c0=0,c1=0.5,alpha={TINY!r}", True, "alpha"),
    ("threshold:c0=0,c1=0.5,alpha=0", False, "alpha"),
    ("threshold:c0=0,c1=0.5,alpha=1e40", True, "alpha"),
    (f"threshold:c0=0,c1=0.5,alpha={ABOVE!r}", False, "alpha"),
    ("threshold:c0=1e40,c1=1e40,alpha=1", True, "c1"),
    (f"threshold:c0=0,c1={ABOVE!r},alpha=1", False, "c1"),
    ("periodic:h=6e-12", True, "h"),  # horizon / 10^12 grid instants
    (f"periodic:h={math.nextafter(6e-12, 0.0)!r}", False, "h"),
    ("periodic:h=1e40", True, "h"),
    (f"periodic:h={ABOVE!r}", False, "h"),
    ("periodic:h=0", False, "h"),
    ("petc:h=6e-12", True, "h"),
    (f"petc:h={math.nextafter(6e-12, 0.0)!r}", False, "h"),
    ("petc:h=1e40", True, "h"),
    (f"petc:h={ABOVE!r}", False, "h"),
    (f"petc:h={-TINY!r}", False, "h"),
]


@pytest.mark.parametrize(("spec", "taken", "key"), BOUNDARIES, ids=[s for s, _, _ in BOUNDARIES])
def test_each_parameter_at_its_boundary_and_one_past(
    spec: str, taken: bool, key: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``check paper-g1 --law SPEC``: the boundary is taken (the report names the law), one float
    past it is one line naming the parameter, exit 2."""
    if taken:
        rep = main_json(capsys, ["check", "paper-g1", "--law", spec, "--json"])
        assert rep["law"]["kind"] == spec.split(":")[0]
        assert law_text(rep["law"]) == parse_law(spec).text()
    else:
        line = main_error(capsys, ["check", "paper-g1", "--law", spec])
        assert f" {key} " in line and ("--law" in line or "law:" in line)


BAD_SPECS = [
    ("bogus", "unknown law 'bogus' (laws: dynamic, static, threshold, periodic, petc)"),
    ("Static", "unknown law 'Static'"),
    ("static:h=1", "law static has no parameter 'h'"),
    ("dynamic:theta=1", "law dynamic has no parameter 'theta'"),
    ("periodic", "law periodic needs h (periodic:h=H)"),
    ("periodic:", "'' is not KEY=VALUE"),
    ("periodic:h", "'h' is not KEY=VALUE"),
    ("periodic:=1", "'=1' is not KEY=VALUE"),
    ("periodic:h=0.1,h=0.2", "h is given twice"),
    ("periodic:h=0.1,k=2", "law periodic has no parameter 'k'"),
    ("periodic:h=abc", "h must be a number, got 'abc'"),
    ("periodic:h=nan", "h must be a finite number"),
    ("periodic:h=inf", "h must be a finite number"),
    ("periodic:h=-0.05", "h must be > 0, got -0.05"),
    ("threshold:c0=0,c1=0.5", "law threshold needs alpha"),
    ("threshold:c1=0.5,alpha=1", "law threshold needs c0"),
    ("threshold:c0=-1,c1=0.5,alpha=1", "c0 must be >= 0, got -1"),
    ("threshold:c0=0,c1=0.5,alpha=-2", "alpha must be > 0, got -2"),
]


@pytest.mark.parametrize(("spec", "needle"), BAD_SPECS, ids=[s for s, _ in BAD_SPECS])
@pytest.mark.parametrize("command", ["check", "simulate"])
def test_a_bad_law_is_one_line_naming_it(
    spec: str, needle: str, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every way a --law can be wrong: one line naming the spec and what is wrong, exit 2."""
    line = main_error(capsys, [command, "paper-g1", "--law", spec], needle)
    assert f"--law: {spec}" in line


SECTIONS = [
    ({"kind": "threshold", "c0": 0, "c1": 0.5, "alpha": 0}, "law: alpha must be > 0, got 0"),
    ({"c0": 0}, "law.kind: must name a law"),
    ({"kind": 3}, "law.kind: must name a law"),
    ({"kind": "periodic", "h": True}, "law.h: must be a number, got True"),
    ({"kind": "periodic", "h": "0.1"}, "law.h: must be a number, got '0.1'"),
    ({"kind": "periodic", "h": 10**400}, "h must be a finite number of magnitude at most 1e40"),
    ({"kind": "periodic", "h": 1e-300}, "more than 10^12 grid instants before the horizon 6"),
    ({"kind": "periodic"}, "law periodic needs h"),
    ({"kind": "static", "rho": 0.5}, "law static has no parameter 'rho'"),
    ("static", "law: must be a mapping"),
]


@pytest.mark.parametrize(("section", "needle"), SECTIONS, ids=[str(s) for s, _ in SECTIONS])
def test_a_bad_law_section_is_one_line_naming_it(
    section: object, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A topology file's law: section, wrong in each way: one line naming the file and the item."""
    doc = paper_doc()
    doc["law"] = section
    path = tmp_path / "t.yaml"
    path.write_text(dump(doc))
    line = main_error(capsys, ["check", str(path)], needle)
    assert str(path) in line


def test_the_law_section_and_the_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A file's law: section is the run's law; --law replaces it; the summary names it under law,
    and the text output names it on its second line."""
    doc = paper_doc()
    doc["law"] = {"kind": "threshold", "c0": 0, "c1": 0.5, "alpha": 0.5}
    path = tmp_path / "t.yaml"
    path.write_text(dump(doc))
    s = main_json(capsys, ["simulate", str(path), "--t-end", "1", "--json"])
    assert s["law"] == {"kind": "threshold", "c0": 0.0, "c1": 0.5, "alpha": 0.5}
    s = main_json(capsys, ["simulate", str(path), "--t-end", "1", "--law", "petc:h=0.01", "--json"])
    assert s["law"] == {"kind": "petc", "h": 0.01}
    assert all(t == round(t / 0.01) * 0.01 for times in s["trigger_times"].values() for t in times)
    from etswarm.cli.main import main

    assert main(["simulate", "paper-g1", "--t-end", "1", "--law", "static"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "law: static" and "(Zeno-free)" not in lines[3]


def test_check_prints_the_law_and_its_conditions(capsys: pytest.CaptureFixture[str]) -> None:
    """check: the law's rule, its conditions and what is known of its Zeno behaviour."""
    from etswarm.cli.main import main

    assert main(["check", "paper-g1", "--law", "threshold:c0=0,c1=0.5,alpha=5"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-2] == "law threshold:c0=0,c1=0.5,alpha=5: fire when ||e_i|| > c0 + c1 exp(-alpha t)"
    assert out[-1] == ("  conditions: c0 >= 0, c1 >= 0, c0 + c1 > 0, alpha > 0: hold; "
                       "with c0 = 0 inter-event times can collapse")  # fmt: skip
    rep = main_json(capsys, ["check", "paper-g1", "--json"])
    assert rep["law"]["kind"] == "dynamic" and "Theorem 2" in rep["law"]["zeno"]


def test_the_spec_reads_back_exactly() -> None:
    """text() and as_dict() give back the same law, every float exact; the limit is the topology's."""
    law = parse_law("threshold:c0=0.1,c1=0.30000000000000004,alpha=1e-7")
    assert parse_law(law.text()) == law == law_from_document(law.as_dict())
    assert law.text() == "threshold:c0=0.1,c1=0.30000000000000004,alpha=1e-07"
    assert law.with_value("c1", 0.25).value("c1") == 0.25
    with pytest.raises(LawError):
        law.with_value("c1", -1.0)
    with pytest.raises(KeyError):
        law.value("h")
    assert MAX_VALUE == MAX_MAGNITUDE
    assert law_text({"kind": "periodic", "h": 0.05, "rule": "x"}) == "periodic:h=0.05"
    assert law_text({}) == "?" and law_from_document(None).kind == "dynamic"


def test_the_api_takes_the_law_as_the_cli_does() -> None:
    """etswarm.Topology.load(..., law=SPEC): the run's law; a bad one is the CLI's line."""
    import etswarm

    run = etswarm.simulate(etswarm.Topology.load("paper-g1", law="petc:h=0.01", horizon=1.0))
    assert run.summary["law"] == {"kind": "petc", "h": 0.01}
    with pytest.raises(etswarm.TopologyError, match=r"^law petc:h=0: h must be > 0, got 0$"):
        etswarm.Topology.load("paper-g1", law="petc:h=0")
