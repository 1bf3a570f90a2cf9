"""Reading and checking a fault plan document (YAML file, flags, or the coordinator's copy).

Every failure is one :class:`etswarm.faults.plan.FaultPlanError` line naming the offending item.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TypeGuard, cast

import yaml

from etswarm.bus.data import JSONValue
from etswarm.faults.plan import Delay, FaultPlan, FaultPlanError, LinkRule

CLOCKS = ("exact", "virtual", "realtime")
MAX_FILE_BYTES = 1 << 20  # a plan is a few rules; anything larger is a mistake, not a plan
# The largest delay parameter (a constant, a uniform bound, an exponential mean), in sim seconds:
# the ceiling of any horizon. An exponential draw is at most 36.8 means (the largest draw below
# 1), so every delay is finite and below 3.7e10 s, and so is every stamp + delay.
MAX_DELAY_S = 1e9
MAX_RULES = 10_000
MAX_AGENT_ENTRIES = 10_000

_TOP_KEYS = ("seed", "links", "agents")
_RULE_KEYS = ("from", "to", "drop", "delay", "window")
_DELAY_KEYS = ("constant", "uniform", "exponential")
_AGENT_KEYS = ("agent", "crash", "pause")
_SEED_LIMIT = 1 << 63  # the seed travels in msgpack and JSON: keep it a signed 64-bit integer

try:  # the C loader is several times faster; PyYAML built without libyaml lacks it
    _Loader: type[yaml.CSafeLoader] | type[yaml.SafeLoader] = yaml.CSafeLoader
except AttributeError:  # pragma: no cover - depends on how PyYAML was built
    _Loader = yaml.SafeLoader

def load_fault_document(path: Path) -> dict[str, JSONValue]:
    """Read a YAML plan file: its raw document, not yet checked (see :func:`parse_fault_plan`).

    Raises FaultPlanError naming the file if it cannot be read, is not a regular file (a named
    pipe is never opened for a blocking read, a device never read), is larger than 1 MiB (told
    before reading), is not YAML, or is not a mapping at the top level.
    """
    from etswarm.topology.limits import FileRefused, read_regular

    label = str(path)
    try:
        data = read_regular(path, MAX_FILE_BYTES)
    except FileRefused as exc:
        raise FaultPlanError(f"{label}: {exc}; not a fault plan") from None
    except OSError as exc:
        raise FaultPlanError(f"{label}: cannot read ({exc.strerror or exc.__class__.__name__})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise FaultPlanError(f"{label}: not UTF-8 text") from None
    try:
        doc = yaml.load(text, Loader=_Loader)  # a safe loader, C or Python
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise FaultPlanError(f"{label}: not valid YAML{where}") from None
    if not isinstance(doc, dict):
        raise FaultPlanError(f"{label}: expected a mapping at the top level, got {_kind(doc)}")
    return doc


class _Checker:
    """Validation of one raw document against one run; each failure is one FaultPlanError line."""

    def __init__(self, agents: Sequence[str], horizon: float, clock: str, label: str) -> None:
        self.label = label
        self.order = list(agents)
        self.known = set(self.order)
        self.horizon = horizon
        self.clock = clock
        # from/to lists by object id: a YAML alias reused in every rule is checked once, so a
        # small file cannot make the check quadratic.
        self._ids_seen: dict[int, frozenset[str]] = {}

    def fail(self, where: str, what: str) -> FaultPlanError:
        return FaultPlanError(f"{self.label}: {where}: {what}")

    # numbers ---------------------------------------------------------------------------------

    def number(self, value: object, where: str) -> float:
        """A finite int or float (not bool, not a string) as a float."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"{_show(value)} is not a number")
        try:
            out = float(value)
        except OverflowError:  # an int too large for a double
            out = math.inf
        if not math.isfinite(out):
            raise self.fail(where, f"{_show(value)} is not a finite number")
        return out

    def sim_time(self, value: object, where: str) -> float:
        """A number in [0, horizon]."""
        out = self.number(value, where)
        if not 0.0 <= out <= self.horizon:
            raise self.fail(where, f"{_show(value)} is outside the run [0, {_show(self.horizon)}]")
        return out

    def pair(self, value: object, where: str, what: str) -> tuple[float, float]:
        """Two finite numbers given as a list."""
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise self.fail(where, f"{_show(value)} is not {what}")
        return self.number(value[0], f"{where}[0]"), self.number(value[1], f"{where}[1]")

    # structure -------------------------------------------------------------------------------

    def mapping(self, value: object, where: str, known: tuple[str, ...]) -> dict[object, object]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a mapping, got {_kind(value)}")
        for key in value:
            if key not in known:
                raise self.fail(where, f"unknown key {_show(key)} (known: {', '.join(known)})")
        return value

    def entries(self, doc: dict[object, object], key: str, limit: int, noun: str) -> list[object]:
        value = doc.get(key)
        if value is None:  # `links:` with nothing under it reads as null: no entries
            return []
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of {noun}, got {_kind(value)}")
        if len(value) > limit:
            raise self.fail(key, f"{len(value)} {noun}, more than the limit of {limit}")
        return value

    def agent_id(self, value: object, where: str) -> str:
        # YAML reads `from: 1` as an int; ids are strings everywhere else, so accept and convert.
        if isinstance(value, int) and not isinstance(value, bool):
            value = str(value)
        if not isinstance(value, str):
            raise self.fail(where, f"{_show(value)} is not an agent id")
        if value not in self.known:
            raise self.fail(where, f"unknown agent {_show(value)} (known: {_few(self.order)})")
        return value

    def ids(self, value: object, where: str) -> frozenset[str] | None:
        """``"*"`` (None), one id, or a non-empty list of ids."""
        if value == "*":
            return None
        if not isinstance(value, list):
            return frozenset([self.agent_id(value, where)])
        seen = self._ids_seen.get(id(value))
        if seen is not None:
            return seen
        if not value:
            raise self.fail(where, 'empty list (give ids, one id, or "*")')
        out = []
        for k, item in enumerate(value):
            if item == "*":
                raise self.fail(f"{where}[{k}]", '"*" stands alone, not in a list')
            out.append(self.agent_id(item, f"{where}[{k}]"))
        self._ids_seen[id(value)] = result = frozenset(out)
        return result

    # the parts of a plan ---------------------------------------------------------------------

    def seed(self, doc: dict[object, object]) -> int:
        value = doc.get("seed", 0)
        if not _is_seed(value):
            raise self.fail("seed", f"{_show(value)} is not an integer in [0, 2**63)")
        return int(value)

    def delay(self, value: object, where: str) -> Delay:
        raw = self.mapping(value, where, _DELAY_KEYS)
        if len(raw) != 1:
            got = ", ".join(str(k) for k in raw) or "none"
            raise self.fail(where, f"give exactly one of constant, uniform, exponential (got {got})")
        ((kind, arg),) = raw.items()
        where = f"{where}.{kind}"
        if kind == "constant":
            a = self.number(arg, where)
            if a < 0.0:
                raise self.fail(where, f"{_show(arg)} is negative")
            return Delay("constant", self.at_most_max_delay(a, where))
        if kind == "uniform":
            lo, hi = self.pair(arg, where, "[low, high]")
            if lo < 0.0:
                raise self.fail(where, f"low bound {_show(cast('list[object]', arg)[0])} is negative")
            if lo > hi:
                raise self.fail(where, f"bounds {_show(arg)} are inverted (low > high)")
            return Delay("uniform", lo, self.at_most_max_delay(hi, where))
        mean = self.number(arg, where)
        if mean <= 0.0:
            raise self.fail(where, f"mean {_show(arg)} is not positive")
        return Delay("exponential", self.at_most_max_delay(mean, where))

    def at_most_max_delay(self, value: float, where: str) -> float:
        if value > MAX_DELAY_S:
            raise self.fail(where, f"{_show(value)} s is over the limit of {MAX_DELAY_S:g} s for a delay")
        return value

    def rule(self, value: object, where: str) -> LinkRule:
        raw = self.mapping(value, where, _RULE_KEYS)
        for key in ("from", "to"):
            if key not in raw:
                raise self.fail(where, f'missing {key!r} (an id, a list of ids, or "*")')
        senders = self.ids(raw["from"], f"{where}.from")
        receivers = self.ids(raw["to"], f"{where}.to")
        drop = 0.0
        if "drop" in raw:
            drop = self.number(raw["drop"], f"{where}.drop")
            if not 0.0 <= drop <= 1.0:
                raise self.fail(f"{where}.drop", f"{_show(raw['drop'])} is outside [0, 1]")
        delay = self.delay(raw["delay"], f"{where}.delay") if "delay" in raw else None
        window = None
        if "window" in raw:
            w = f"{where}.window"
            start, until = self.pair(raw["window"], w, "[from, until]")
            if start > until:
                raise self.fail(w, f"{_show(raw['window'])} is inverted (from > until)")
            self.sim_time(start, f"{w}[0]")
            self.sim_time(until, f"{w}[1]")
            window = (start, until)
        return LinkRule(senders, receivers, drop, delay, window)

    def agent_entry(self, value: object, where: str) -> tuple[str, float] | tuple[str, float, float]:
        raw = self.mapping(value, where, _AGENT_KEYS)
        if "agent" not in raw:
            raise self.fail(where, "missing 'agent'")
        agent = self.agent_id(raw["agent"], f"{where}.agent")
        if ("crash" in raw) == ("pause" in raw):
            both = "not both" if "crash" in raw else "neither given"
            raise self.fail(where, f"give one of crash or pause ({both})")
        if "crash" in raw:
            return agent, self.sim_time(raw["crash"], f"{where}.crash")
        p = f"{where}.pause"
        if self.clock != "realtime":
            raise self.fail(p, f"pausing needs the realtime clock (this run uses the {self.clock} clock)")
        at, duration = self.pair(raw["pause"], p, "[at, duration]")
        given = cast("list[object]", raw["pause"])  # a pair: pair() checked it
        self.sim_time(at, f"{p}[0]")
        if duration <= 0.0:
            raise self.fail(f"{p}[1]", f"duration {_show(given[1])} is not positive")
        if duration > self.horizon:  # and so its wall time is within the run's (t_end / speed)
            longer = f"duration {_show(given[1])} is longer than the run ({_show(self.horizon)})"
            raise self.fail(f"{p}[1]", longer)
        return agent, at, duration


def parse_fault_plan(
    doc: object,
    *,
    agents: Sequence[str],
    horizon: float,
    clock: str,
    label: str = "faults",
) -> FaultPlan:
    """Check a raw plan document against the run and build the plan.

    Parameters
    ----------
    doc : the document (a mapping with ``seed``, ``links``, ``agents``; each optional).
    agents : the run's agent ids, in file order (named in messages about unknown ids).
    horizon : the run's end in sim seconds; windows, crashes and pauses lie in [0, horizon].
    clock : ``"exact"``, ``"virtual"`` or ``"realtime"``; pauses need ``"realtime"``.
    label : what the messages start with (the file name, usually).

    Raises FaultPlanError, one line ``{label}: {item}: {what is wrong}``, at the first problem.
    """
    if clock not in CLOCKS:
        raise FaultPlanError(f"{label}: unknown clock {clock!r} (known: {', '.join(CLOCKS)})")
    if isinstance(horizon, bool) or not isinstance(horizon, int | float) or not 0.0 <= horizon < math.inf:
        raise FaultPlanError(f"{label}: horizon {horizon!r} is not a finite number >= 0")
    check = _Checker(agents, float(horizon), clock, label)
    if not isinstance(doc, dict):
        raise FaultPlanError(f"{label}: expected a mapping at the top level, got {_kind(doc)}")
    check.mapping(doc, "top level", _TOP_KEYS)
    seed = check.seed(doc)
    rules = check.entries(doc, "links", MAX_RULES, "rules")
    entries = check.entries(doc, "agents", MAX_AGENT_ENTRIES, "agent entries")
    links = tuple(check.rule(raw, f"links[{k}]") for k, raw in enumerate(rules))
    crashes: list[tuple[str, float]] = []
    pauses: list[tuple[str, float, float]] = []
    crashed_at: dict[str, int] = {}
    for k, raw in enumerate(entries):
        entry = check.agent_entry(raw, f"agents[{k}]")
        if len(entry) == 2:
            agent = entry[0]
            if agent in crashed_at:
                raise check.fail(
                    f"agents[{k}].crash", f"agent {agent!r} already crashes in agents[{crashed_at[agent]}]"
                )
            crashed_at[agent] = k
            crashes.append(entry)
        else:
            pauses.append(entry)
    if check.order and len(crashed_at) == len(check.order):
        last = max(crashed_at.values())
        raise check.fail(
            f"agents[{last}].crash", "every agent crashes: the consensus error and the gauge drift are "
            "over the agents alive at the horizon, so leave at least one",
        )  # fmt: skip
    return FaultPlan(seed=seed, links=links, crashes=tuple(crashes), pauses=tuple(pauses))


def shorthand_rule(drop: float | None, delay: float | None) -> dict[str, JSONValue] | None:
    """The raw rule that ``--drop P`` and ``--delay S`` stand for (None when neither is given).

    ``{from: "*", to: "*", drop: P, delay: {constant: S}}``, with only the keys given.
    """
    if drop is None and delay is None:
        return None
    rule: dict[str, JSONValue] = {"from": "*", "to": "*"}
    if drop is not None:
        rule["drop"] = drop
    if delay is not None:
        rule["delay"] = {"constant": delay}
    return rule


def build_plan(
    doc: dict[str, JSONValue] | None,
    *,
    drop: float | None,
    delay: float | None,
    seed: int | None,
    agents: Sequence[str],
    horizon: float,
    clock: str,
    label: str,
) -> FaultPlan:
    """The run's plan: the ``--faults`` file's document (or none) with the shorthands folded in.

    The ``--drop``/``--delay`` rule is appended after the file's rules: the first matching rule
    decides, so it covers the copies no file rule matched. ``seed`` (``--fault-seed``), when not
    None, overrides the file's seed. A plan that does nothing is ``FaultPlan()``.
    """
    # Check the flags under their own names: "links[3].drop" would point into a file that has no
    # fourth rule.
    check = _Checker(agents, 0.0, "exact", label)
    if drop is not None:
        value = check.number(drop, "--drop")
        if not 0.0 <= value <= 1.0:
            raise check.fail("--drop", f"{_show(drop)} is outside [0, 1]")
    if delay is not None and check.number(delay, "--delay") < 0.0:
        raise check.fail("--delay", f"{_show(delay)} is negative")
    if delay is not None:
        check.at_most_max_delay(delay, "--delay")
    if seed is not None and not _is_seed(seed):
        raise check.fail("--fault-seed", f"{_show(seed)} is not an integer in [0, 2**63)")
    merged: dict[str, JSONValue] = dict(doc) if doc is not None else {}
    rule = shorthand_rule(drop, delay)
    if rule is not None:
        links = merged.get("links")
        if links is None:
            merged["links"] = [rule]
        elif isinstance(links, list):
            merged["links"] = [*links, rule]  # a copy: the caller's document is not changed
        # anything else is left as it is, for parse_fault_plan to name
    if seed is not None:
        merged["seed"] = seed
    plan = parse_fault_plan(merged, agents=agents, horizon=horizon, clock=clock, label=label)
    return plan if plan.active else FaultPlan()


def shadowed_shorthand(plan: FaultPlan, drop: float | None, delay: float | None, label: str) -> str | None:
    """The warning for ``--drop``/``--delay`` beside a plan file whose rule from ``*`` to ``*``,
    always, decides every copy before the shorthand's rule (appended last) can: None if none."""
    given = [name for name, value in (("--drop", drop), ("--delay", delay)) if value is not None]
    if not given:
        return None
    for k, rule in enumerate(plan.links[:-1]):
        if rule.senders is None and rule.receivers is None and rule.window is None:
            options = " and ".join(given)
            return (f"{options}: rule links[{k}] of {label} (from '*' to '*', always) decides every copy "
                    f"first, so {options} changes nothing")  # fmt: skip
    return None


# --- message helpers --------------------------------------------------------------------------


def _is_seed(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < _SEED_LIMIT


def _show(value: object, limit: int = 40) -> str:
    """A value for a message: its repr, cut short so that one bad item cannot flood the line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(value: object) -> str:
    return "nothing" if value is None else type(value).__name__


def _few(ids: Iterable[str], count: int = 6) -> str:
    ids = list(ids)
    shown = ", ".join(repr(i) for i in ids[:count])
    return shown if len(ids) <= count else f"{shown}, ... ({len(ids)} agents)"
