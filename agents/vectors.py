"""The core's small-vector arithmetic, in the operation order the results are pinned to.

Each sum is the plain left-to-right one of Python 3.11's ``sum`` (``0.0 + p0 + p1 + ...``), written
as an index loop on tuples and lists (not sequences) so that the compiled kernel
(bus/native.py) runs it on C doubles: with d of a few entries the call overhead of
``sum(map(...))`` and of ``zip`` was most of a plan's cost.
"""

from __future__ import annotations

from collections.abc import Iterable

Vector = tuple[float, ...]
Matrix = tuple[Vector, ...]


def dot(row: Vector, v: list[float]) -> float:
    """``sum_k row[k] v[k]`` over the shorter of the two, left to right from 0.0."""
    total = 0.0
    for k in range(min(len(row), len(v))):
        total += row[k] * v[k]
    return total


def matvec(m: Matrix, v: list[float]) -> list[float]:
    """``m v``, each row by :func:`dot`."""
    return [dot(row, v) for row in m]


def flow(x: Vector, s: Vector, tau: float) -> Vector:
    """``x + s tau``, componentwise (the closed-form state between two events)."""
    return tuple([x[k] + s[k] * tau for k in range(min(len(x), len(s)))])


def saturate(u: list[float], level: float) -> list[float]:
    """``sat_D(u)``: each component clipped to ``[-level, level]`` (paper, eq. 1)."""
    return [level if v > level else -level if v < -level else v for v in u]


def scaled(m: Matrix, k: float) -> Matrix:
    """``k m``."""
    return tuple([tuple([k * v for v in row]) for row in m])


def summed(ms: Iterable[Matrix], d: int) -> Matrix:
    """The sum of d x d matrices, entry by entry in the order given, from 0.0."""
    total = [[0.0] * d for _ in range(d)]
    for m in ms:
        for r in range(d):
            for c in range(d):
                total[r][c] += m[r][c]
    return tuple([tuple(row) for row in total])


class InputRows:
    """What agent i's input is made of (eqs. 7 / 17), from its row of the topology.

    ``u_hat = drive - (sum_j |A_ij| + sum_l |B_il|) x_hat_i + sum_j A_ij x_hat_j``, with
    ``drive = sum_l B_il w_l``; ``gather`` holds, per component, the row of
    ``[-(sum_j |A_ij| + sum_l |B_il|) | A_i1 ... A_ik]`` that multiplies the stack
    ``[x_hat_i; x_hat_j ...]``: one product per component and replan.
    """

    def __init__(
        self,
        weights: tuple[Matrix, ...],
        signs: tuple[int, ...],
        input_weights: tuple[Matrix, ...],
        input_signs: tuple[int, ...],
        input_values: tuple[Vector, ...],
        d: int,
    ) -> None:
        self.abs = tuple([scaled(w, float(s)) for w, s in zip(weights, signs, strict=True)])
        self.abs_in_sum = summed(
            [scaled(w, float(s)) for w, s in zip(input_weights, input_signs, strict=True)], d
        )
        drive = [0.0] * d
        for w, v in zip(input_weights, input_values, strict=True):
            drive = [a + b for a, b in zip(drive, matvec(w, list(v)), strict=True)]
        self.drive: Vector = tuple(drive)
        degree = summed([*self.abs, self.abs_in_sum], d)
        self.gather: Matrix = tuple(
            [tuple([-v for v in degree[r]] + [v for w in weights for v in w[r]]) for r in range(d)]
        )
