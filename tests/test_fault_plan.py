"""Fault plans (DESIGN section 7): the draws, the fates, the file format and every bad plan named."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from etswarm.faults.parse import build_plan, load_fault_document, parse_fault_plan, shorthand_rule
from etswarm.faults.plan import Delay, FaultPlan, FaultPlanError, LinkRule, uniform_draw

pytestmark = pytest.mark.pure

AGENTS = ["1", "2", "3", "4", "5"]
HORIZON = 6.0
EVERYONE = LinkRule(None, None)


def parse(doc: Any, clock: str = "virtual") -> FaultPlan:
    return parse_fault_plan(doc, agents=AGENTS, horizon=HORIZON, clock=clock, label="plan.yaml")


def plan_of(*rules: LinkRule, seed: int = 0) -> FaultPlan:
    return FaultPlan(seed=seed, links=rules)


def reference_draw(seed: int, kind: str, s: str, r: str, q: int) -> float:
    """The contract's formula, written out again here so that the module is checked against it."""
    h = hashlib.blake2b(f"{seed}/{kind}/{s}/{r}/{q}".encode(), digest_size=8)
    return int(h.hexdigest(), 16) / 2**64


# --- the draws ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("seed", "kind", "s", "r", "q"),
    [(0, "drop", "1", "2", 2), (7, "delay", "5", "3", 41), (2**63 - 1, "drop", "a", "b", 10**9)],
)
def test_uniform_draw_is_the_contracts_formula(seed: int, kind: str, s: str, r: str, q: int) -> None:
    """uniform_draw equals blake2b of "seed/kind/s/r/q" (8 bytes, big-endian) over 2**64, in [0, 1)."""
    u = uniform_draw(seed, kind, s, r, q)
    assert u == reference_draw(seed, kind, s, r, q)
    assert 0.0 <= u < 1.0


def test_uniform_draw_known_value() -> None:
    """A pinned value, so that a change of the formula anywhere shows up as a changed number."""
    assert uniform_draw(7, "drop", "1", "2", 3) == 0.502078619503146


# --- fates --------------------------------------------------------------------------------------


def test_no_rules_delivers_everything_at_once() -> None:
    """The empty plan is inactive and every copy is delivered at once."""
    plan = FaultPlan()
    assert not plan.active
    assert all(plan.fate("1", "2", q, 0.1 * q) == 0.0 for q in range(1, 50))


def test_initial_broadcast_is_never_faulted() -> None:
    """seq 1 is delivered at once even under a rule that drops everything."""
    plan = plan_of(LinkRule(None, None, drop=1.0))
    assert plan.fate("1", "2", 1, 0.0) == 0.0
    assert plan.fate("1", "2", 2, 0.0) is None


def test_drop_one_drops_and_drop_zero_never() -> None:
    """drop 1.0 drops every copy (seq >= 2); drop 0.0 delivers every copy at once."""
    all_dropped = plan_of(LinkRule(None, None, drop=1.0))
    none_dropped = plan_of(LinkRule(None, None, drop=0.0))
    for q in range(2, 500):
        assert all_dropped.fate("2", "3", q, 1.0) is None
        assert none_dropped.fate("2", "3", q, 1.0) == 0.0


def test_window_is_half_open_on_the_stamp() -> None:
    """A window [1, 3) holds stamps 1.0 and just below 3.0, not 3.0 nor just below 1.0."""
    plan = plan_of(LinkRule(None, None, drop=1.0, window=(1.0, 3.0)))
    assert plan.fate("1", "2", 5, math.nextafter(1.0, 0.0)) == 0.0
    assert plan.fate("1", "2", 5, 1.0) is None
    assert plan.fate("1", "2", 5, math.nextafter(3.0, 0.0)) is None
    assert plan.fate("1", "2", 5, 3.0) == 0.0


def test_first_matching_rule_wins() -> None:
    """A pass rule for 1 -> 2 shadows a later drop-everything rule; other links fall through to it."""
    plan = plan_of(
        LinkRule(frozenset({"1"}), frozenset({"2"})),
        LinkRule(None, None, drop=1.0),
    )
    assert plan.fate("1", "2", 4, 0.5) == 0.0
    assert plan.fate("2", "1", 4, 0.5) is None
    assert plan.fate("1", "3", 4, 0.5) is None


def test_rule_matches_sender_receiver_and_window() -> None:
    """LinkRule.matches checks from, to and window; None means every agent."""
    rule = LinkRule(frozenset({"1"}), frozenset({"2", "5"}), window=(1.0, 3.0))
    assert rule.matches("1", "5", 2.0)
    assert not rule.matches("2", "5", 2.0)
    assert not rule.matches("1", "3", 2.0)
    assert not rule.matches("1", "2", 3.0)
    assert EVERYONE.matches("x", "y", 1e9)


def test_constant_delay_is_the_constant() -> None:
    """A constant delay delays every copy by exactly that amount."""
    plan = plan_of(LinkRule(None, None, delay=Delay("constant", 0.25)))
    assert {plan.fate("1", "2", q, 0.0) for q in range(2, 100)} == {0.25}


def test_uniform_delay_is_the_formula() -> None:
    """A uniform [a, b] delay is a + (b - a) u("delay") with the contract's draw."""
    plan = plan_of(LinkRule(None, None, delay=Delay("uniform", 0.01, 0.05)), seed=3)
    for q in range(2, 100):
        u = reference_draw(3, "delay", "4", "1", q)
        assert plan.fate("4", "1", q, 0.0) == 0.01 + (0.05 - 0.01) * u


def test_exponential_delay_is_the_formula() -> None:
    """An exponential delay is -mean log1p(-u("delay")) with the contract's draw."""
    plan = plan_of(LinkRule(None, None, delay=Delay("exponential", 0.02)), seed=11)
    for q in range(2, 100):
        u = reference_draw(11, "delay", "2", "3", q)
        assert plan.fate("2", "3", q, 0.0) == -0.02 * math.log1p(-u)


def test_exponential_draw_at_the_top_is_finite() -> None:
    """u can round up to exactly 1.0 (chance 2**-54): the exponential draw stays finite there."""
    d = Delay("exponential", 1.0).draw(1.0)
    assert math.isfinite(d) and d > 0


def test_drop_and_delay_use_separate_draws() -> None:
    """Copies not dropped under drop P are those with u("drop") >= P, and get their u("delay") delay."""
    plan = plan_of(LinkRule(None, None, drop=0.5, delay=Delay("uniform", 0.0, 1.0)), seed=5)
    for q in range(2, 200):
        fate = plan.fate("3", "4", q, 0.0)
        if reference_draw(5, "drop", "3", "4", q) < 0.5:
            assert fate is None
        else:
            assert fate == reference_draw(5, "delay", "3", "4", q)


def test_fates_are_deterministic_and_depend_on_the_seed() -> None:
    """The same plan gives the same fates on every asking; another seed gives other fates."""
    rule = LinkRule(None, None, drop=0.3, delay=Delay("exponential", 0.01))
    copies = [(s, r, q) for s in AGENTS for r in AGENTS if s != r for q in range(2, 30)]
    first = [plan_of(rule, seed=1).fate(s, r, q, 0.5) for s, r, q in copies]
    again = [plan_of(rule, seed=1).fate(s, r, q, 0.5) for s, r, q in reversed(copies)]
    other = [plan_of(rule, seed=2).fate(s, r, q, 0.5) for s, r, q in copies]
    assert first == again[::-1]
    assert first != other


def test_drop_fraction_is_close_to_p() -> None:
    """Over 10,000 copies, drop 0.3 drops a fraction within 0.02 of 0.3."""
    plan = plan_of(LinkRule(None, None, drop=0.3), seed=9)
    dropped = sum(plan.fate("1", "2", q, 0.0) is None for q in range(2, 10_002))
    assert abs(dropped / 10_000 - 0.3) < 0.02


# --- the document form --------------------------------------------------------------------------

FULL_DOC: dict[str, Any] = {
    "seed": 7,
    "links": [
        {"from": 1, "to": ["2", 5], "drop": 1, "window": [1, 3.0]},
        {"from": "3", "to": "*", "delay": {"constant": 0.5}},
        {"from": "*", "to": "4", "drop": 0.1, "delay": {"uniform": [0.0, 0.02]}},
        {"from": "*", "to": "*", "delay": {"exponential": 0.01}},
    ],
    "agents": [{"agent": 5, "crash": 2}, {"agent": "3", "pause": [1.0, 0.5]}],
}


def test_parse_reads_the_design_example() -> None:
    """The DESIGN example parses: integer ids become strings, numbers floats, order is kept."""
    plan = parse(FULL_DOC, clock="realtime")
    assert plan.seed == 7
    assert plan.links[0] == LinkRule(frozenset({"1"}), frozenset({"2", "5"}), drop=1.0, window=(1.0, 3.0))
    assert plan.links[1] == LinkRule(frozenset({"3"}), None, delay=Delay("constant", 0.5))
    assert plan.links[2].delay == Delay("uniform", 0.0, 0.02)
    assert plan.links[3].delay == Delay("exponential", 0.01)
    assert plan.crashes == (("5", 2.0),)
    assert plan.pauses == (("3", 1.0, 0.5),)
    assert plan.active


def test_to_dict_from_dict_round_trip() -> None:
    """to_dict is plain JSON-safe data, and from_dict of it gives the same plan back."""
    plan = parse(FULL_DOC, clock="realtime")
    doc = plan.to_dict()
    assert json.loads(json.dumps(doc)) == doc
    again = parse_fault_plan(doc, agents=AGENTS, horizon=HORIZON, clock="realtime")
    assert again == plan
    assert again.to_dict() == doc


def test_empty_document_is_the_empty_plan() -> None:
    """{} and null lists give FaultPlan()."""
    assert parse({}) == FaultPlan()
    assert parse({"links": None, "agents": None}) == FaultPlan()


def test_load_fault_document_reads_yaml(tmp_path: Path) -> None:
    """A YAML file is read as its raw document."""
    path = tmp_path / "plan.yaml"
    path.write_text('seed: 7\nlinks:\n  - {from: "1", to: ["2", "5"], drop: 1.0, window: [1.0, 3.0]}\n')
    doc = load_fault_document(path)
    assert doc == {"seed": 7, "links": [{"from": "1", "to": ["2", "5"], "drop": 1.0, "window": [1.0, 3.0]}]}


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (None, "cannot read"),
        (b"links: [\n", "not valid YAML at line"),
        (b"- 1\n- 2\n", "expected a mapping at the top level"),
        (b"", "expected a mapping at the top level"),
        (b"\xff\xfe\x00", "not UTF-8"),
        (b"#" * (1 << 20) + b"\n", "larger than"),
    ],
)
def test_load_fault_document_names_the_file(tmp_path: Path, content: bytes | None, needle: str) -> None:
    """A missing, broken, non-mapping or oversized file is one line naming the file."""
    path = tmp_path / "bad.yaml"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(FaultPlanError) as info:
        load_fault_document(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    assert needle in message


# --- build_plan and the shorthands --------------------------------------------------------------


def build(doc: dict[str, Any] | None, **flags: Any) -> FaultPlan:
    args: dict[str, Any] = {"drop": None, "delay": None, "seed": None, **flags}
    return build_plan(doc, agents=AGENTS, horizon=HORIZON, clock="virtual", label="run", **args)


def test_shorthand_rule() -> None:
    """--drop/--delay make one rule for every link; neither makes none."""
    assert shorthand_rule(None, None) is None
    assert shorthand_rule(0.2, None) == {"from": "*", "to": "*", "drop": 0.2}
    assert shorthand_rule(0.2, 0.01) == {"from": "*", "to": "*", "drop": 0.2, "delay": {"constant": 0.01}}


def test_build_plan_appends_the_shorthand_after_the_file_rules() -> None:
    """The shorthand rule comes last, so a file rule decides the copies it matches."""
    doc = {"links": [{"from": "1", "to": "2"}]}
    before = copy.deepcopy(doc)
    plan = build(doc, drop=1.0)
    assert doc == before  # the caller's document is not changed
    assert plan.links == (LinkRule(frozenset({"1"}), frozenset({"2"})), LinkRule(None, None, drop=1.0))
    assert plan.fate("1", "2", 3, 0.0) == 0.0
    assert plan.fate("2", "1", 3, 0.0) is None


def test_build_plan_seed_overrides_the_file() -> None:
    """--fault-seed replaces the file's seed; without it the file's seed stands."""
    doc = {"seed": 7, "links": [{"from": "*", "to": "*", "drop": 0.5}]}
    assert build(doc).seed == 7
    assert build(doc, seed=3).seed == 3
    assert build(None, drop=0.1, seed=4) == FaultPlan(4, (LinkRule(None, None, drop=0.1),))


def test_build_plan_without_faults_is_the_empty_plan() -> None:
    """No file and no shorthands (even with a seed) is FaultPlan(), inactive."""
    assert build(None) == FaultPlan()
    assert build(None, seed=5) == FaultPlan()
    assert build({"seed": 5}) == FaultPlan()


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        ({"drop": 1.5}, "run: --drop: 1.5 is outside [0, 1]"),
        ({"drop": math.nan}, "run: --drop: nan is not a finite number"),
        ({"delay": -0.1}, "run: --delay: -0.1 is negative"),
        ({"seed": -1}, "run: --fault-seed: -1"),
    ],
)
def test_build_plan_names_the_flag(flags: dict[str, Any], needle: str) -> None:
    """A bad --drop, --delay or --fault-seed is named as the flag, not as a rule of a file."""
    with pytest.raises(FaultPlanError, match="^" + re.escape(needle)):
        build(None, **flags)


# --- bad plans ----------------------------------------------------------------------------------


def with_rule(**rule: Any) -> dict[str, Any]:
    return {"links": [{"from": "*", "to": "*", **rule}]}


def with_agent(**entry: Any) -> dict[str, Any]:
    return {"agents": [{"agent": "5", "crash": 1.0}, entry]}


BAD_PLANS: list[tuple[str, Any, str]] = [
    # (case id, document, what the message must contain after "plan.yaml: ")
    ("top-list", [1, 2], "expected a mapping at the top level"),
    ("top-unknown", {"seed": 1, "link": []}, "top level: unknown key 'link'"),
    ("seed-negative", {"seed": -1}, "seed: -1"),
    ("seed-bool", {"seed": True}, "seed: True"),
    ("seed-float", {"seed": 1.0}, "seed: 1.0"),
    ("seed-huge", {"seed": 2**63}, "seed: 9223372036854775808"),
    ("links-not-list", {"links": {"from": "*"}}, "links: expected a list"),
    ("links-too-many", {"links": [{"from": "*", "to": "*"}] * 10_001}, "links: 10001 rules"),
    ("rule-not-mapping", {"links": ["*"]}, "links[0]: expected a mapping"),
    ("rule-unknown", with_rule(dorp=0.5), "links[0]: unknown key 'dorp'"),
    ("rule-no-from", {"links": [{"to": "*"}]}, "links[0]: missing 'from'"),
    ("rule-no-to", {"links": [{"from": "*"}]}, "links[0]: missing 'to'"),
    ("from-unknown", {"links": [{"from": "9", "to": "*"}]}, "links[0].from: unknown agent '9' (known: '1'"),
    ("to-unknown-in-list", {"links": [{"from": "*", "to": ["2", 8]}]}, "links[0].to[1]: unknown agent '8'"),
    ("to-empty", {"links": [{"from": "*", "to": []}]}, "links[0].to: empty list"),
    ("to-star-in-list", {"links": [{"from": "*", "to": ["*", "1"]}]}, "links[0].to[0]"),
    ("to-bool", {"links": [{"from": "*", "to": True}]}, "links[0].to: True is not an agent id"),
    ("drop-high", with_rule(drop=1.5), "links[0].drop: 1.5 is outside [0, 1]"),
    ("drop-negative", with_rule(drop=-0.1), "links[0].drop: -0.1 is outside [0, 1]"),
    ("drop-nan", with_rule(drop=math.nan), "links[0].drop: nan is not a finite number"),
    ("drop-string", with_rule(drop="0.5"), "links[0].drop: '0.5' is not a number"),
    ("drop-bool", with_rule(drop=True), "links[0].drop: True is not a number"),
    ("delay-number", with_rule(delay=0.1), "links[0].delay: expected a mapping"),
    ("delay-none", with_rule(delay={}), "links[0].delay: give exactly one of"),
    ("delay-two", with_rule(delay={"constant": 1, "exponential": 1}), "links[0].delay: give exactly one"),
    ("delay-unknown", with_rule(delay={"normal": 1}), "links[0].delay: unknown key 'normal'"),
    ("constant-negative", with_rule(delay={"constant": -1}), "links[0].delay.constant: -1 is negative"),
    ("constant-inf", with_rule(delay={"constant": math.inf}), "links[0].delay.constant: inf"),
    ("constant-huge-int", with_rule(delay={"constant": 10**400}), "links[0].delay.constant: 1000"),
    ("uniform-one", with_rule(delay={"uniform": [0.1]}), "links[0].delay.uniform: [0.1]"),
    ("uniform-inverted", with_rule(delay={"uniform": [0.2, 0.1]}), "links[0].delay.uniform: bounds"),
    ("uniform-negative", with_rule(delay={"uniform": [-0.1, 0.1]}), "links[0].delay.uniform: low bound"),
    ("uniform-nan", with_rule(delay={"uniform": [0.0, math.nan]}), "links[0].delay.uniform[1]: nan"),
    ("exponential-zero", with_rule(delay={"exponential": 0}), "links[0].delay.exponential: mean 0"),
    ("exponential-str", with_rule(delay={"exponential": "1"}), "links[0].delay.exponential: '1'"),
    ("window-three", with_rule(window=[0, 1, 2]), "links[0].window: [0, 1, 2]"),
    ("window-inverted", with_rule(window=[3.0, 1.0]), "links[0].window: [3.0, 1.0] is inverted"),
    ("window-after", with_rule(window=[1.0, 7.0]), "links[0].window[1]: 7.0 is outside the run [0, 6.0]"),
    ("window-before", with_rule(window=[-1.0, 1.0]), "links[0].window[0]: -1.0 is outside"),
    ("window-inf", with_rule(window=[1.0, math.inf]), "links[0].window[1]: inf is not a finite number"),
    ("agents-not-list", {"agents": "5"}, "agents: expected a list"),
    ("agents-too-many", {"agents": [{"agent": "5", "crash": 1.0}] * 10_001}, "agents: 10001 agent entries"),
    ("agent-unknown-key", with_agent(agent="4", crash=1.0, when=2), "agents[1]: unknown key 'when'"),
    ("agent-missing", with_agent(crash=1.0), "agents[1]: missing 'agent'"),
    ("agent-unknown", with_agent(agent="9", crash=1.0), "agents[1].agent: unknown agent '9'"),
    ("agent-neither", with_agent(agent="4"), "agents[1]: give one of crash or pause (neither given)"),
    ("agent-both", with_agent(agent="4", crash=1.0, pause=[1.0, 1.0]), "agents[1]: give one of crash"),
    ("crash-late", with_agent(agent="4", crash=6.5), "agents[1].crash: 6.5 is outside the run [0, 6.0]"),
    ("crash-nan", with_agent(agent="4", crash=math.nan), "agents[1].crash: nan is not a finite number"),
    (
        "crash-twice",
        with_agent(agent=5, crash=3.0),
        "agents[1].crash: agent '5' already crashes in agents[0]",
    ),
    (
        "pause-virtual",
        with_agent(agent="3", pause=[1.0, 0.5]),
        "agents[1].pause: pausing needs the realtime clock (this run uses the virtual clock)",
    ),
]

BAD_REALTIME_PLANS: list[tuple[str, Any, str]] = [
    ("pause-scalar", with_agent(agent="3", pause=1.0), "agents[1].pause: 1.0 is not [at, duration]"),
    ("pause-late", with_agent(agent="3", pause=[7.0, 0.5]), "agents[1].pause[0]: 7.0 is outside"),
    (
        "pause-zero",
        with_agent(agent="3", pause=[1.0, 0.0]),
        "agents[1].pause[1]: duration 0.0 is not positive",
    ),
    ("pause-inf", with_agent(agent="3", pause=[1.0, math.inf]), "agents[1].pause[1]: inf is not a finite"),
]


def check_bad(doc: Any, needle: str, clock: str) -> None:
    with pytest.raises(FaultPlanError) as info:
        parse(doc, clock=clock)
    message = str(info.value)
    assert "\n" not in message
    assert len(message) < 200
    assert message.startswith("plan.yaml: ")
    assert needle in message, message


@pytest.mark.parametrize(("doc", "needle"), [c[1:] for c in BAD_PLANS], ids=[c[0] for c in BAD_PLANS])
def test_bad_plan_is_one_line_naming_the_item(doc: Any, needle: str) -> None:
    """Each bad plan raises FaultPlanError: one line, starting with the label, naming the item."""
    check_bad(doc, needle, clock="virtual")


@pytest.mark.parametrize(
    ("doc", "needle"), [c[1:] for c in BAD_REALTIME_PLANS], ids=[c[0] for c in BAD_REALTIME_PLANS]
)
def test_bad_pause_is_one_line_naming_the_item(doc: Any, needle: str) -> None:
    """Each bad pause (on the realtime clock, where pauses are allowed) is named on one line."""
    check_bad(doc, needle, clock="realtime")


def test_later_rules_are_named_by_index() -> None:
    """An error in the second rule says links[1], not links[0]."""
    doc = {"links": [{"from": "*", "to": "*"}, {"from": "*", "to": "*", "drop": 2}]}
    with pytest.raises(FaultPlanError, match=r"^plan\.yaml: links\[1\]\.drop: 2 is outside \[0, 1\]$"):
        parse(doc)


def test_unknown_agent_lists_a_few_known_ids() -> None:
    """Many agents: the message shows a few ids and the count, not all of them."""
    many = [str(i) for i in range(1, 101)]
    with pytest.raises(FaultPlanError) as info:
        parse_fault_plan({"links": [{"from": "x", "to": "*"}]}, agents=many, horizon=1.0, clock="exact")
    assert "known: '1', '2'" in str(info.value) and "(100 agents)" in str(info.value)


def test_message_newlines_are_folded() -> None:
    """FaultPlanError folds a multi-line message into one line."""
    assert str(FaultPlanError("faults:\n  links[0]:  bad")) == "faults: links[0]: bad"


def test_bad_run_parameters_are_refused() -> None:
    """An unknown clock or a non-finite horizon is refused, named."""
    with pytest.raises(FaultPlanError, match="unknown clock 'wall'"):
        parse_fault_plan({}, agents=AGENTS, horizon=1.0, clock="wall")
    with pytest.raises(FaultPlanError, match="horizon inf"):
        parse_fault_plan({}, agents=AGENTS, horizon=math.inf, clock="exact")


def test_aliased_id_lists_are_checked_once() -> None:
    """10,000 rules sharing one long `to` list (a YAML alias) are checked fast and correctly."""
    shared = AGENTS * 2000
    doc = {"links": [{"from": "*", "to": shared, "drop": 0.5}] * 10_000}
    plan = parse(doc)
    assert len(plan.links) == 10_000
    assert plan.links[-1].receivers == frozenset(AGENTS)
