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


class InputRows:
    """What agent i's input is made of (eqs. 7 / 17), from its row of the topology.

    ``u_hat = drive - (sum_j |A_ij| + sum_l |B_il|) x_hat_i + sum_j A_ij x_hat_j``, with
    ``drive = sum_l B_il w_l``; ``gather`` holds, per component, the row of
    ``[-(sum_j |A_ij| + sum_l |B_il|) | A_i1 ... A_ik]`` that multiplies the stack
    ``[x_hat_i; x_hat_j ...]``: one product per component and replan. Every sum runs left to
    right from 0.0 on a C double (a thousand agents are set up per run).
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
        self._weights = weights
        self._signs = signs
        self._d = d
        # sum_l |B_il| (|B| = sgn(B) B) and sum_l B_il w_l, from 0.0 in the inputs' order
        in_sum: list[list[float]] = []
        drive: list[float] = []
        for r in range(d):
            row: list[float] = []
            for c in range(d):
                acc = 0.0
                for m in range(len(input_weights)):
                    acc += float(input_signs[m]) * input_weights[m][r][c]
                row.append(acc)
            in_sum.append(row)
            total = 0.0
            for m in range(len(input_weights)):
                total += dot(input_weights[m][r], list(input_values[m]))
            drive.append(total)
        self._in_sum = in_sum
        self.drive: Vector = tuple(drive)
        degree = self.degree_of(list(range(len(weights))))
        gather: list[Vector] = []
        for r in range(d):
            entries = [-v for v in degree[r]]
            for w in weights:
                entries.extend(w[r])
            gather.append(tuple(entries))
        self.gather: Matrix = tuple(gather)

    def degree_of(self, present: list[int]) -> Matrix:
        """``sum_j |A_ij| + sum_l |B_il|`` over the neighbours at the indices ``present`` (in
        that order, from 0.0), the input edges' sum added last."""
        d, weights, signs, in_sum = self._d, self._weights, self._signs, self._in_sum
        degree: list[Vector] = []
        for r in range(d):
            row: list[float] = []
            for c in range(d):
                acc = 0.0
                for k in present:
                    acc += float(signs[k]) * weights[k][r][c]
                acc += in_sum[r][c]
                row.append(acc)
            degree.append(tuple(row))
        return tuple(degree)


def float_vector(values: Iterable[float]) -> Vector | None:
    """``values`` as a tuple of floats, or None."""
    if type(values) is tuple and all(type(v) is float for v in values):
        return values  # already one (every clock passes a broadcast's own tuple): no copy
    try:
        return tuple(map(float, values))
    except (TypeError, ValueError):
        return None
