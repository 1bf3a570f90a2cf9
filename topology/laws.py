"""Which triggering law a run uses, as data: :class:`LawSpec`, read from ``--law SPEC`` or a
topology's ``law:`` section and checked here (docs/design.md, Trigger laws).

The laws and their parameters (the formulas are in each law's module, ``etswarm.agents.laws``):

* ``dynamic``: the paper's eqs. (9)-(10), the default; no parameters (the protocol's are its own);
* ``static``: fire when ``varpi_i ||e_i||^2 > g_i``; no parameters;
* ``threshold:c0=C0,c1=C1,alpha=A``: fire when ``||e_i|| > c0 + c1 exp(-alpha t)``, with
  ``c0, c1 >= 0``, ``c0 + c1 > 0``, ``alpha > 0``;
* ``periodic:h=H`` and ``petc:h=H``: grid instants ``k H``, ``H > 0`` (and, checked with the
  horizon by the topology, at most 10^12 of them before it: each must be a distinct float).

Every parameter is a finite number of magnitude at most 1e40 (the limit of every protocol
parameter, ``etswarm.topology.limits.MAX_MAGNITUDE``). A bad spec is one :class:`LawError` line
naming the law and the parameter. Pure and light: an agent process parses the law it is given.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

MAX_VALUE = 1e40  # etswarm.topology.limits.MAX_MAGNITUDE (not imported: it imports dataclasses)
MAX_GRID_INSTANTS = 10**12  # periodic and petc: grid instants before the horizon, each a distinct float
PARAMETERS: dict[str, tuple[str, ...]] = {
    "dynamic": (),
    "static": (),
    "threshold": ("c0", "c1", "alpha"),
    "periodic": ("h",),
    "petc": ("h",),
}
SYNTAX = {
    "dynamic": "dynamic",
    "static": "static",
    "threshold": "threshold:c0=C0,c1=C1,alpha=A",
    "periodic": "periodic:h=H",
    "petc": "petc:h=H",
}


class LawError(ValueError):
    """A law spec that cannot be run: one line naming the law and the parameter."""


class LawSpec(NamedTuple):
    """A law and its parameters, in :data:`PARAMETERS` order (checked: make one with :func:`law_spec`)."""

    kind: str
    params: tuple[tuple[str, float], ...] = ()

    def value(self, name: str) -> float:
        """The parameter ``name`` (KeyError if the law has none of that name)."""
        for key, v in self.params:
            if key == name:
                return v
        raise KeyError(f"law {self.kind} has no parameter {name!r}")

    def as_dict(self) -> dict[str, str | float]:
        """``{"kind": ..., <params>}``: the ``law`` of every summary, the topology's ``law:`` section."""
        out: dict[str, str | float] = {"kind": self.kind}
        for key, v in self.params:
            out[key] = v
        return out

    def text(self) -> str:
        """The spec as ``--law`` takes it (``threshold:c0=0,c1=0.5,alpha=0.5``), every float exact."""
        if not self.params:
            return self.kind
        return self.kind + ":" + ",".join(f"{k}={_number(v)}" for k, v in self.params)

    def with_value(self, name: str, value: float) -> LawSpec:
        """The same law with parameter ``name`` set to ``value`` (checked)."""
        return law_spec(self.kind, {**dict(self.params), name: value})


DYNAMIC = LawSpec("dynamic")


def _number(v: float) -> str:
    short = format(v, "g")
    return short if float(short) == v else repr(v)


def _known(kind: str, where: str) -> tuple[str, ...]:
    names = PARAMETERS.get(kind)
    if names is None:
        raise LawError(f"{where}: unknown law {kind!r} (laws: {', '.join(PARAMETERS)})")
    return names


def _checked(kind: str, values: Mapping[str, float], where: str) -> tuple[tuple[str, float], ...]:
    names = _known(kind, where)
    for key in values:
        if key not in names:
            have = f"its parameters: {', '.join(names)}" if names else "it has no parameters"
            raise LawError(f"{where}: law {kind} has no parameter {key!r} ({have}; {SYNTAX[kind]})")
    for key in names:
        if key not in values:
            raise LawError(f"{where}: law {kind} needs {key} ({SYNTAX[kind]})")
        v = values[key]
        if not math.isfinite(v) or abs(v) > MAX_VALUE:
            raise LawError(f"{where}: {key} must be a finite number of magnitude at most 1e40, got {v!r}")
    bad = _condition(kind, values)
    if bad is not None:
        raise LawError(f"{where}: {bad}")
    return tuple((key, float(values[key])) for key in names)


def _condition(kind: str, v: Mapping[str, float]) -> str | None:
    """The law's conditions on its parameters (docs/design.md, Trigger laws), or what breaks them."""
    if kind == "threshold":
        for key in ("c0", "c1"):
            if not v[key] >= 0.0:
                return f"{key} must be >= 0, got {_number(v[key])}"
        if not v["c0"] + v["c1"] > 0.0:
            return "c0 + c1 must be > 0 (a zero threshold fires at every instant), got c0 = c1 = 0"
        if not v["alpha"] > 0.0:
            return f"alpha must be > 0, got {_number(v['alpha'])}"
    elif kind in ("periodic", "petc") and not v["h"] > 0.0:
        return f"h must be > 0, got {_number(v['h'])}"
    return None


def law_spec(kind: str, values: Mapping[str, float] | None = None, where: str = "law") -> LawSpec:
    """A checked :class:`LawSpec` of ``kind`` with parameters ``values``; LawError if bad."""
    return LawSpec(kind, _checked(kind, values or {}, where))


def parse_law(text: str) -> LawSpec:
    """``--law SPEC``: ``KIND`` or ``KIND:KEY=VALUE,...`` (``threshold:c0=0,c1=0.5,alpha=0.5``)."""
    where = f"--law {text}"  # the CLI drops "--law ": argparse names the option
    kind, colon, rest = text.strip().partition(":")
    _known(kind, where)
    values: dict[str, float] = {}
    if colon:
        for item in rest.split(","):
            key, eq, raw = item.strip().partition("=")
            if not eq or not key:
                raise LawError(f"{where}: {item.strip()!r} is not KEY=VALUE ({SYNTAX[kind]})")
            if key in values:
                raise LawError(f"{where}: {key} is given twice")
            try:
                values[key] = float(raw)
            except ValueError:
                raise LawError(f"{where}: {key} must be a number, got {raw!r}") from None
    return law_spec(kind, values, where)


def law_from_document(doc: object, where: str = "law") -> LawSpec:
    """A topology's ``law:`` section (``{kind: threshold, c0: 0, c1: 0.5, alpha: 0.5}``), also the
    ``law`` an agent receives in its configuration; None is the default law."""
    if doc is None:
        return DYNAMIC
    if not isinstance(doc, Mapping):
        raise LawError(f"{where}: must be a mapping {{kind: ..., <parameters>}}, got {type(doc).__name__}")
    kind = doc.get("kind")
    if not isinstance(kind, str):
        raise LawError(f"{where}.kind: must name a law ({', '.join(PARAMETERS)})")
    values: dict[str, float] = {}
    for key, v in doc.items():
        if key == "kind":
            continue
        if not isinstance(key, str):
            raise LawError(f"{where}: a parameter name must be a string, got {key!r}")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise LawError(f"{where}.{key}: must be a number, got {v!r}")
        if isinstance(v, int) and abs(v) > MAX_VALUE:
            v = math.inf  # refused below as over the limit (without converting a huge int)
        values[key] = float(v)
    return law_spec(kind, values, where)


def check_grid(spec: LawSpec, horizon: float, where: str = "law") -> None:
    """periodic and petc: at most :data:`MAX_GRID_INSTANTS` grid instants before the horizon (each
    ``k h`` must be a distinct float, exactly computed); LawError if ``h`` is finer."""
    if spec.kind in ("periodic", "petc"):
        h = spec.value("h")
        if horizon / h > MAX_GRID_INSTANTS:
            raise LawError(
                f"{where}: h = {_number(h)} gives more than 10^12 grid instants before the horizon "
                f"{_number(horizon)} (h must be at least horizon / 10^12)"
            )


# What each law does and what its parameters must satisfy, in words (``etswarm check`` prints them).
RULE = {
    "dynamic": "theta_i (varpi_i ||e_i||^2 - g_i) > psi_i, psi_i by eq. (10) (the paper's eqs. 9-10)",
    "static": "varpi_i ||e_i||^2 > g_i (eq. 9 as theta -> infinity; no psi)",
    "threshold": "||e_i|| > c0 + c1 exp(-alpha t)",
    "periodic": "every agent at t = k h, whatever its error",
    "petc": "at t = k h, if varpi_i ||e_i||^2 > g_i",
}
CONDITIONS = {
    "dynamic": "the protocol's conditions (rho in [0, 1), delta in [0, 1], beta > 0, psi0 > 0, "
    "theta > (1 - delta) / beta)",
    "static": "rho in [0, 1) (the protocol's)",
    "threshold": "c0 >= 0, c1 >= 0, c0 + c1 > 0, alpha > 0",
    "periodic": "h > 0, at most 10^12 grid instants before the horizon",
    "petc": "h > 0, at most 10^12 grid instants before the horizon",
}
ZENO = {
    "dynamic": "Zeno-free (the paper's Theorem 2)",
    "static": "no lower bound on inter-event times is proven",
    "threshold": "Zeno-free if c0 > 0 (Seyboth et al. 2013); with c0 = 0 inter-event times can collapse",
    "periodic": "inter-event times are multiples of h",
    "petc": "inter-event times are multiples of h",
}


def zeno_free(spec: LawSpec) -> bool:
    """Whether the law's inter-event times have a positive lower bound (proven, or by construction)."""
    if spec.kind == "threshold":
        return spec.value("c0") > 0.0
    return spec.kind in ("dynamic", "periodic", "petc")


def describe(spec: LawSpec) -> dict[str, str]:
    """The law in words: its rule, its conditions and what is known of its Zeno behaviour."""
    zeno = ZENO[spec.kind]
    if spec.kind == "threshold":
        zeno = ZENO["threshold"].split(";")[0 if spec.value("c0") > 0.0 else 1].strip()
    return {"rule": RULE[spec.kind], "conditions": CONDITIONS[spec.kind], "zeno": zeno}


def law_text(doc: Mapping[str, object]) -> str:
    """``--law``'s text of a ``law`` map (a summary's, a check report's): its kind and the parameters
    it has, in order; other keys are ignored, and a map without a known kind reads as its kind."""
    kind = str(doc.get("kind", "?"))
    names = PARAMETERS.get(kind, ())
    values = [(k, v) for k in names if isinstance(v := doc.get(k), int | float)]
    if not values:
        return kind
    return kind + ":" + ",".join(f"{k}={_number(float(v))}" for k, v in values)
