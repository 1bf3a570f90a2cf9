"""Fault plans (DESIGN section 7): what happens to each copy of a broadcast on its way to one neighbour.

A plan is plain data, checked once against the run (agent ids, horizon, clock) and then asked,
copy by copy, for the copy's fate. The rules, which every clock shares:

- The copy of broadcast (sender s, seq q, stamped t) to receiver r is decided by the first link
  rule whose ``from`` holds s, ``to`` holds r and ``window`` [from, until) holds t; no such rule:
  delivered at once. The initial broadcast (seq 1) is set-up and never faulted.
- It is dropped if ``uniform_draw(seed, "drop", s, r, q) < drop``; else its delay is the rule's
  delay drawn at ``uniform_draw(seed, "delay", s, r, q)`` (no delay: delivered at once).
- The draws hash (seed, kind, s, r, q) only: the same plan gives the same fates on every clock,
  in every process, in any order of asking.

Crashes and pauses are carried here as data; acting on them is the clocks' business.
This module is pure (standard library and pyyaml): the shells and the exact clock import it alike.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

CLOCKS = ("exact", "virtual", "realtime")
MAX_FILE_BYTES = 1 << 20  # a plan is a few rules; anything larger is a mistake, not a plan
MAX_RULES = 10_000
MAX_AGENT_ENTRIES = 10_000

_TOP_KEYS = ("seed", "links", "agents")
_RULE_KEYS = ("from", "to", "drop", "delay", "window")
_DELAY_KEYS = ("constant", "uniform", "exponential")
_AGENT_KEYS = ("agent", "crash", "pause")
_SEED_LIMIT = 1 << 63  # the seed travels in msgpack and JSON: keep it a signed 64-bit integer
# The largest double below 1: uniform_draw can round up to exactly 1.0 (chance 2**-54), where
# log1p(-u) has no value; the exponential draw uses this instead.
_BELOW_ONE = math.nextafter(1.0, 0.0)

try:  # the C loader is several times faster; PyYAML built without libyaml lacks it
    _Loader: Any = yaml.CSafeLoader
except AttributeError:  # pragma: no cover - depends on how PyYAML was built
    _Loader = yaml.SafeLoader


class FaultPlanError(ValueError):
    """A fault plan that cannot be used; the message is ONE line naming the offending item."""

    def __init__(self, message: str) -> None:
        # The CLI prints this verbatim on one line, so fold any newline a caller let through.
        super().__init__(" ".join(message.split()))


def uniform_draw(seed: int, kind: str, sender: str, receiver: str, seq: int) -> float:
    """The plan's uniform number in [0, 1] for one copy: a hash, the same in every process.

    ``kind`` is ``"drop"`` or ``"delay"``, so the two draws of one copy are independent. The
    value is below 1 except with chance 2**-54, where the division rounds up to exactly 1.0.
    """
    digest = hashlib.blake2b(f"{seed}/{kind}/{sender}/{receiver}/{seq}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") / 2**64


@dataclass(frozen=True)
class Delay:
    """A delay distribution in sim seconds.

    ``a`` is the delay (constant), the low bound (uniform) or the mean (exponential); ``b`` is
    the high bound of a uniform delay and unused otherwise.
    """

    kind: Literal["constant", "uniform", "exponential"]
    a: float
    b: float = 0.0

    def draw(self, u: float) -> float:
        """The delay at the uniform number ``u`` in [0, 1) (inverse transform sampling)."""
        if self.kind == "constant":
            return self.a
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        return -self.a * math.log1p(-min(u, _BELOW_ONE))

    def to_dict(self) -> dict[str, Any]:
        """The YAML form: ``{constant: S}``, ``{uniform: [A, B]}`` or ``{exponential: MEAN}``."""
        if self.kind == "uniform":
            return {"uniform": [self.a, self.b]}
        return {self.kind: self.a}


@dataclass(frozen=True)
class LinkRule:
    """One ``links`` entry: which copies it decides, and what happens to them.

    ``senders`` and ``receivers`` are sets of agent ids, None for ``"*"`` (every agent);
    ``window`` is [from, until) in sim seconds on the copy's stamp, None for always.
    """

    senders: frozenset[str] | None
    receivers: frozenset[str] | None
    drop: float = 0.0
    delay: Delay | None = None
    window: tuple[float, float] | None = None

    def matches(self, sender: str, receiver: str, t: float) -> bool:
        """Whether this rule decides the copy from ``sender`` to ``receiver`` stamped ``t``."""
        if self.senders is not None and sender not in self.senders:
            return False
        if self.receivers is not None and receiver not in self.receivers:
            return False
        return self.window is None or self.window[0] <= t < self.window[1]

    def to_dict(self) -> dict[str, Any]:
        """The YAML form, normalised: ids as sorted lists, only the keys that say something."""
        out: dict[str, Any] = {"from": _ids_out(self.senders), "to": _ids_out(self.receivers)}
        if self.drop:
            out["drop"] = self.drop
        if self.delay is not None:
            out["delay"] = self.delay.to_dict()
        if self.window is not None:
            out["window"] = list(self.window)
        return out


@dataclass(frozen=True)
class FaultPlan:
    """A checked fault plan: the link rules in file order, crashes and pauses.

    ``crashes`` holds (agent, sim time) and ``pauses`` (agent, at, duration), both in plan order.
    ``FaultPlan()`` is the empty plan: every copy delivered at once.
    """

    seed: int = 0
    links: tuple[LinkRule, ...] = ()
    crashes: tuple[tuple[str, float], ...] = ()
    pauses: tuple[tuple[str, float, float], ...] = ()

    @property
    def active(self) -> bool:
        """Whether the plan does anything at all (any rule, crash or pause)."""
        return bool(self.links or self.crashes or self.pauses)

    def fate(self, sender: str, receiver: str, seq: int, t: float) -> float | None:
        """None: dropped; 0.0: delivered at once; > 0: the delay in sim seconds.

        For the copy of ``sender``'s broadcast number ``seq``, stamped ``t``, to ``receiver``.
        Called for every copy of every broadcast: hashes are computed only when a rule needs them.
        """
        if seq == 1 or not self.links:
            return 0.0
        for rule in self.links:
            if rule.matches(sender, receiver, t):
                break
        else:
            return 0.0
        drop = rule.drop
        # drop 1.0 needs no draw (and stays a drop in the 2**-54 case where the draw is 1.0).
        if drop >= 1.0 or (drop > 0.0 and uniform_draw(self.seed, "drop", sender, receiver, seq) < drop):
            return None
        delay = rule.delay
        if delay is None:
            return 0.0
        if delay.kind == "constant":
            return delay.a
        return delay.draw(uniform_draw(self.seed, "delay", sender, receiver, seq))

    def to_dict(self) -> dict[str, Any]:
        """The plan's YAML document, normalised; plain data (JSON and msgpack safe).

        Crash entries come before pause entries; :meth:`from_dict` gives this plan back.
        """
        agents: list[dict[str, Any]] = [{"agent": a, "crash": t} for a, t in self.crashes]
        agents += [{"agent": a, "pause": [at, d]} for a, at, d in self.pauses]
        return {"seed": self.seed, "links": [r.to_dict() for r in self.links], "agents": agents}

    @classmethod
    def from_dict(
        cls,
        doc: Any,
        *,
        agents: Sequence[str],
        horizon: float,
        clock: str,
        label: str = "faults",
    ) -> FaultPlan:
        """The same as :func:`parse_fault_plan`."""
        return parse_fault_plan(doc, agents=agents, horizon=horizon, clock=clock, label=label)


def _ids_out(ids: frozenset[str] | None) -> str | list[str]:
    return "*" if ids is None else sorted(ids)


# --- reading and checking ---------------------------------------------------------------------


def load_fault_document(path: Path) -> dict[str, Any]:
    """Read a YAML plan file: its raw document, not yet checked (see :func:`parse_fault_plan`).

    Raises FaultPlanError naming the file if it cannot be read, is larger than 1 MiB, is not
    YAML, or is not a mapping at the top level.
    """
    label = str(path)
    try:
        with open(path, "rb") as fh:
            # Read one byte past the limit rather than trusting a stat taken before the read.
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise FaultPlanError(f"{label}: cannot read ({exc.strerror or exc.__class__.__name__})") from None
    if len(data) > MAX_FILE_BYTES:
        raise FaultPlanError(f"{label}: larger than {MAX_FILE_BYTES} bytes (1 MiB); not a fault plan")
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

    def number(self, value: Any, where: str) -> float:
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

    def sim_time(self, value: Any, where: str) -> float:
        """A number in [0, horizon]."""
        out = self.number(value, where)
        if not 0.0 <= out <= self.horizon:
            raise self.fail(where, f"{_show(value)} is outside the run [0, {_show(self.horizon)}]")
        return out

    def pair(self, value: Any, where: str, what: str) -> tuple[float, float]:
        """Two finite numbers given as a list."""
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise self.fail(where, f"{_show(value)} is not {what}")
        return self.number(value[0], f"{where}[0]"), self.number(value[1], f"{where}[1]")

    # structure -------------------------------------------------------------------------------

    def mapping(self, value: Any, where: str, known: tuple[str, ...]) -> dict[Any, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a mapping, got {_kind(value)}")
        for key in value:
            if key not in known:
                raise self.fail(where, f"unknown key {_show(key)} (known: {', '.join(known)})")
        return value

    def entries(self, doc: dict[Any, Any], key: str, limit: int, noun: str) -> list[Any]:
        value = doc.get(key)
        if value is None:  # `links:` with nothing under it reads as null: no entries
            return []
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of {noun}, got {_kind(value)}")
        if len(value) > limit:
            raise self.fail(key, f"{len(value)} {noun}, more than the limit of {limit}")
        return value

    def agent_id(self, value: Any, where: str) -> str:
        # YAML reads `from: 1` as an int; ids are strings everywhere else, so accept and convert.
        if isinstance(value, int) and not isinstance(value, bool):
            value = str(value)
        if not isinstance(value, str):
            raise self.fail(where, f"{_show(value)} is not an agent id")
        if value not in self.known:
            raise self.fail(where, f"unknown agent {_show(value)} (known: {_few(self.order)})")
        return value

    def ids(self, value: Any, where: str) -> frozenset[str] | None:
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

    def seed(self, doc: dict[Any, Any]) -> int:
        value = doc.get("seed", 0)
        if not _is_seed(value):
            raise self.fail("seed", f"{_show(value)} is not an integer in [0, 2**63)")
        return int(value)

    def delay(self, value: Any, where: str) -> Delay:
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
            return Delay("constant", a)
        if kind == "uniform":
            lo, hi = self.pair(arg, where, "[low, high]")
            if lo < 0.0:
                raise self.fail(where, f"low bound {_show(arg[0])} is negative")
            if lo > hi:
                raise self.fail(where, f"bounds {_show(arg)} are inverted (low > high)")
            return Delay("uniform", lo, hi)
        mean = self.number(arg, where)
        if mean <= 0.0:
            raise self.fail(where, f"mean {_show(arg)} is not positive")
        return Delay("exponential", mean)

    def rule(self, value: Any, where: str) -> LinkRule:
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

    def agent_entry(self, value: Any, where: str) -> tuple[str, float] | tuple[str, float, float]:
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
        self.sim_time(at, f"{p}[0]")
        if duration <= 0.0:
            raise self.fail(f"{p}[1]", f"duration {_show(raw['pause'][1])} is not positive")
        return agent, at, duration


def parse_fault_plan(
    doc: Any,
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
    return FaultPlan(seed=seed, links=links, crashes=tuple(crashes), pauses=tuple(pauses))


def shorthand_rule(drop: float | None, delay: float | None) -> dict[str, Any] | None:
    """The raw rule that ``--drop P`` and ``--delay S`` stand for (None when neither is given).

    ``{from: "*", to: "*", drop: P, delay: {constant: S}}``, with only the keys given.
    """
    if drop is None and delay is None:
        return None
    rule: dict[str, Any] = {"from": "*", "to": "*"}
    if drop is not None:
        rule["drop"] = drop
    if delay is not None:
        rule["delay"] = {"constant": delay}
    return rule


def build_plan(
    doc: dict[str, Any] | None,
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
    if seed is not None and not _is_seed(seed):
        raise check.fail("--fault-seed", f"{_show(seed)} is not an integer in [0, 2**63)")
    merged: dict[str, Any] = dict(doc) if doc is not None else {}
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


# --- message helpers --------------------------------------------------------------------------


def _is_seed(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < _SEED_LIMIT


def _show(value: Any, limit: int = 40) -> str:
    """A value for a message: its repr, cut short so that one bad item cannot flood the line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


def _few(ids: Iterable[str], count: int = 6) -> str:
    ids = list(ids)
    shown = ", ".join(repr(i) for i in ids[:count])
    return shown if len(ids) <= count else f"{shown}, ... ({len(ids)} agents)"
