"""Hypothesis strategies, all in one place (attrs' habit)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from hypothesis import strategies as st

from etswarm.agents.law import Interval

finite = {"allow_nan": False, "allow_infinity": False}


@st.composite
def intervals(draw: st.DrawFn, max_gain: float = 2e4) -> Interval:
    """A physically consistent trigger interval: e0, s in R^3 give a, b, c; g >= 0; psi0 > 0."""
    d = 3
    level = draw(st.floats(0.05, 2.0))
    s = np.array(draw(st.lists(st.floats(-1.0, 1.0, **finite), min_size=d, max_size=d))) * level
    e0 = np.array(draw(st.lists(st.floats(-0.05, 0.05, **finite), min_size=d, max_size=d)))
    if draw(st.booleans()):
        e0 = np.zeros(d)  # just after the agent's own broadcast
    beta = draw(st.floats(0.1, 5.0))
    delta = draw(st.floats(0.0, 1.0))
    theta = (1 - delta) / beta + draw(st.floats(0.01, 2.0))
    return Interval(
        a=float(s @ s),
        b=-2.0 * float(e0 @ s),
        c=float(e0 @ e0),
        g=draw(st.floats(0.0, 0.9)) * float(s @ s) / max(level, 1e-12) * level,
        psi0=draw(st.floats(1e-3, 2.0)),
        gain=draw(st.floats(1.0, max_gain)),
        theta=theta,
        beta=beta,
        delta=delta,
    )


@st.composite
def humped_intervals(draw: st.DrawFn) -> Interval:
    """Intervals whose F rises to an interior local maximum before turning up for good.

    e0 = lam s with lam > 1 makes F'(0) > 0 > F''(0) (see tests/test_law.py), so F has a
    hump that a tuned psi0 can make touch zero: the tangency case.
    """
    s = np.array(draw(st.lists(st.floats(0.1, 0.5), min_size=3, max_size=3)))
    lam = draw(st.floats(1.5, 5.0))
    e0 = lam * s
    a = float(s @ s)
    return Interval(
        a=a,
        b=-2.0 * float(e0 @ s),
        c=float(e0 @ e0),
        g=0.0,
        psi0=1.0,
        gain=draw(st.floats(0.02, 1.0)) / a,
        theta=0.5,
        beta=1.0,
        delta=1.0,
    )


@st.composite
def balanced_documents(draw: st.DrawFn, max_agents: int = 8) -> dict[str, object]:
    """A random structurally balanced topology document (the generator, random seed and size)."""
    from etswarm.topology.generate import random_network_document

    n = draw(st.integers(2, max_agents))
    seed = draw(st.integers(0, 2**31 - 1))
    degree = draw(st.floats(1.0, 5.0))
    return random_network_document(n, seed=seed, mean_degree=degree, gain="paper")


@st.composite
def idle_fault_plans(draw: st.DrawFn, agents: Sequence[str], horizon: float) -> dict[str, object]:
    """A fault plan document whose every rule has drop 0 and no delay (or a zero one)."""
    some = st.lists(st.sampled_from(list(agents)), min_size=1, max_size=3, unique=True)
    ids = st.one_of(st.just("*"), some)
    rules = []
    for _ in range(draw(st.integers(1, 4))):
        rule: dict[str, object] = {"from": draw(ids), "to": draw(ids), "drop": 0.0}
        if draw(st.booleans()):
            rule["delay"] = {"constant": 0.0}
        if draw(st.booleans()):
            a = draw(st.floats(0.0, horizon))
            rule["window"] = [a, draw(st.floats(a, horizon))]
        rules.append(rule)
    return {"seed": draw(st.integers(0, 2**32)), "links": rules}


@st.composite
def recorded_counts(
    draw: st.DrawFn, max_agents: int = 4, max_sent: int = 40
) -> tuple[list[str], dict[str, list[int]], dict[str, int]]:
    """What a recorder may hold at the end of a run: agents, each one's recorded seqs and the
    counts their summaries give. Some agents are exact (seqs 1..sent, in any order); others
    have gaps, repeats, seqs above their count, or no summary at all."""
    agents = [str(k) for k in range(1, draw(st.integers(1, max_agents)) + 1)]
    seqs: dict[str, list[int]] = {}
    sent: dict[str, int] = {}
    for a in agents:
        n = draw(st.integers(1, max_sent))
        got = list(range(1, n + 1))
        if draw(st.booleans()):  # a faulty record: lose, repeat or add some
            got = [s for s in got if draw(st.integers(0, 9)) != 0]
            got += draw(st.lists(st.sampled_from(range(1, n + 1)), max_size=3))
            got += draw(st.lists(st.integers(n + 1, n + 5), max_size=2))
        seqs[a] = draw(st.permutations(got))
        if draw(st.integers(0, 7)) > 0:  # mostly a summary; sometimes a count off by a little
            sent[a] = max(1, n + draw(st.sampled_from([0, 0, 0, -1, 1])))
    return agents, seqs, sent


@st.composite
def crossing_intervals(draw: st.DrawFn) -> Interval:
    """Intervals whose F is negative at 0 and positive at tau = 3, so that the event is in (0, 3].

    With ``|e0| <= |s|``, ``||e(3)||^2 >= 4 a``; psi never exceeds ``max(psi0, delta g / beta)``
    (eq. 10 without its error term); psi0 = ``theta max(varpi c - g, 0) + u`` makes ``F(0) <= -u``,
    and a gain above ``(theta g + u + delta g / beta) / (3 theta a)`` makes ``F(3) > 0``.
    """
    d = 3
    level = draw(st.floats(0.05, 2.0))
    mags = draw(st.lists(st.floats(0.1, 1.0), min_size=d, max_size=d))
    signs = draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=d, max_size=d))
    s = np.array(mags) * np.array(signs) * level
    a = float(s @ s)
    direction = np.array(draw(st.lists(st.floats(-1.0, 1.0, **finite), min_size=d, max_size=d)))
    norm = float(np.linalg.norm(direction))
    e0 = np.zeros(d) if norm < 1e-3 else direction / norm * math.sqrt(a) * draw(st.floats(0.0, 1.0))
    beta = draw(st.floats(0.1, 5.0))
    delta = draw(st.floats(0.0, 1.0))
    theta = (1 - delta) / beta + draw(st.floats(0.01, 2.0))
    g = draw(st.floats(0.0, 0.9)) * a
    u = draw(st.floats(1e-3, 2.0))
    gain = max(draw(st.floats(1.0, 2e4)), 2.0 * (theta * g + u + delta * g / beta) / (3.0 * theta * a))
    c = float(e0 @ e0)
    return Interval(a=a, b=-2.0 * float(e0 @ s), c=c, g=g, psi0=theta * max(gain * c - g, 0.0) + u,
                    gain=gain, theta=theta, beta=beta, delta=delta)  # fmt: skip


# Values at and around every bound and type of the hot messages (etswarm.bus.wire, etswarm.bus.messages).
WIRE_EDGES: tuple[object, ...] = (
    None, True, False, 0, 1, -1, 2, 2**32 - 1, 2**32, 2**63 - 1, 2**63, 2**64 - 1, -(2**63),
    0.0, -0.0, 1.0, 2.5, -1.0, 5e-324, -5e-324, 1e10, 1.0000000000000002e10, 1e300,
    math.inf, -math.inf, math.nan, "", "1", "a" * 256, "a" * 257, "fire", "deliver", "crash", "kill",
    "start", "stop", "done", "state", "é", b"fire", b"", [], [0.0], [1], [True], ["1"], [math.inf],
    [0.5] * 64, [0.5] * 65, [math.nan] * 65, [[0.0]], {}, {"a": 1}, (0.0,),
)  # fmt: skip
WIRE_KEYS = ("seq", "t", "x_hat", "wall", "step", "agent", "kind", "sender", "t_end", "t0", "speed",
             "cause", "cause_agent", "cause_seq", "t_next", "next_kind", "next_sender", "next_seq",
             "extra", "")  # fmt: skip


@st.composite
def wire_maps(draw: st.DrawFn, valid: dict[str, object]) -> dict[str, object]:
    """A message map near ``valid``: fields kept, dropped, or set to an edge value or a drawn
    number, and keys added, in a drawn order."""
    out: dict[str, object] = {}
    values = st.one_of(
        st.sampled_from(WIRE_EDGES), st.integers(-(2**63), 2**64 - 1), st.floats(),
        st.text(max_size=3), st.lists(st.floats(), max_size=3),
    )
    for key, value in valid.items():
        action = draw(st.sampled_from(("keep", "keep", "drop", "set")))
        if action == "keep":
            out[key] = value
        elif action == "set":
            out[key] = draw(values)
    for key in draw(st.lists(st.sampled_from(WIRE_KEYS), max_size=2)):
        out[key] = draw(values)
    keys = draw(st.permutations(list(out)))
    return {k: out[k] for k in keys}


@st.composite
def sequencer_plans(draw: st.DrawFn, n: int) -> tuple[float, int, int, int] | None:
    """An answer's plan for a sequencer of n agents: None, a firing or a delivery, at times on a
    coarse grid (so that ties are common), some past a horizon of 2.5."""
    t = draw(st.sampled_from([0.5, 1.0, 1.0, 1.5, 2.0, 2.5, 3.0]))
    kind = draw(st.sampled_from(["none", "fire", "deliver"]))
    if kind == "none":
        return None
    if kind == "fire":
        return (t, 2, -1, 0)
    return (t, 1, draw(st.integers(0, n - 1)), draw(st.integers(1, 4)))


# Data a recording message holds: what msgpack decodes to, and what the recorder adds (floats of
# every kind, NaN and infinities included, non-ASCII text, nesting).
json_data = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**64), 2**64) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)


# Messages as the recorder holds them for a chunk: (topic, log time, publish time, sequence,
# payload size), the log times often tied and far apart, some payloads past a chunk's size.
recording_batches = st.lists(
    st.tuples(
        st.sampled_from(["/a", "/b", "/agent/1/state", "/swarm"]),
        st.integers(0, 2**63) | st.integers(0, 20),
        st.integers(0, 2**64 - 1),
        st.integers(0, 2**32 - 1),
        st.integers(0, 3000) | st.just(0),
    ),
    max_size=60,
)


@st.composite
def condition_coefficients(draw: st.DrawFn) -> tuple[float, float, float, float]:
    """``(a, b, c, g)`` of an interval as the core makes them: ``||e||^2 = a tau^2 + b tau + c``
    from e0 and s in R^3 (``a = s.s``, ``b = -2 e0.s``, ``c = e0.e0``), ``g = rho u.s >= 0``."""
    d = 3
    level = draw(st.floats(0.05, 2.0))
    s = np.array(draw(st.lists(st.floats(-1.0, 1.0, **finite), min_size=d, max_size=d))) * level
    e0 = np.array(draw(st.lists(st.floats(-0.2, 0.2, **finite), min_size=d, max_size=d)))
    if draw(st.booleans()):
        e0 = np.zeros(d)  # just after the agent's own broadcast
    a = float(s @ s)
    return a, -2.0 * float(e0 @ s), float(e0 @ e0), draw(st.floats(0.0, 0.99)) * a


@st.composite
def threshold_laws(draw: st.DrawFn) -> tuple[float, float, float]:
    """``(c0, c1, alpha)`` of a threshold law: c0 often 0 (the shrinking threshold), c1 and alpha
    over the range where the threshold and the error meet within a few seconds."""
    c0 = draw(st.sampled_from([0.0, 0.0, 1e-3, 0.02, 0.1]))
    return c0, draw(st.floats(1e-3, 1.0)), draw(st.floats(0.05, 8.0))


@st.composite
def fault_plans(draw: st.DrawFn, agents: Sequence[str], horizon: float) -> dict[str, object]:
    """A fault plan document: drops, delays (constant, uniform, exponential), partitions (drop 1.0
    in a window) and at most one crash, on random links."""
    some = st.lists(st.sampled_from(list(agents)), min_size=1, max_size=3, unique=True)
    ids = st.one_of(st.just("*"), some)
    rules: list[dict[str, object]] = []
    for _ in range(draw(st.integers(0, 3))):
        rule: dict[str, object] = {"from": draw(ids), "to": draw(ids)}
        kind = draw(st.sampled_from(["drop", "delay", "partition"]))
        if kind == "drop":
            rule["drop"] = draw(st.sampled_from([0.1, 0.3, 0.5]))
        elif kind == "delay":
            rule["delay"] = draw(st.sampled_from([
                {"constant": 0.01}, {"uniform": [0.0, 0.05]}, {"exponential": 0.02}]))  # fmt: skip
        else:
            a = draw(st.sampled_from([0.0, 0.2, 0.5]))
            rule["drop"], rule["window"] = 1.0, [a, min(horizon, a + 0.4)]
        rules.append(rule)
    doc: dict[str, object] = {"seed": draw(st.integers(0, 2**32)), "links": rules}
    if draw(st.booleans()):
        crash = draw(st.sampled_from([0.3, 0.7]))
        doc["agents"] = [{"agent": draw(st.sampled_from(list(agents))), "crash": crash}]
    return doc
