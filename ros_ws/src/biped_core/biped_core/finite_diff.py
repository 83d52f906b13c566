"""Finite-difference Jacobians, written once: the points to evaluate and the quotients.

The two halves are separate so that a caller can evaluate the points of several
Jacobians in one parallel sweep (``parallel.pmap``) and assemble each afterwards.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def points(x: np.ndarray, step: float, central: bool = True) -> list[np.ndarray]:
    """x + h e_i and x - h e_i for each coordinate i, interleaved (central), or x + h e_i."""
    x = np.asarray(x, dtype=float)
    out = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = step
        out += [x + e, x - e] if central else [x + e]
    return out


def quotients(values: Sequence, step: float, central: bool = True, f0=None) -> np.ndarray:
    """The Jacobian from f at ``points(x, step, central)`` (and f0 = f(x) if forward):
    column i is (f(x + h e_i) - f(x - h e_i)) / 2h, or (f(x + h e_i) - f0) / h."""
    vals = [np.atleast_1d(np.asarray(v, dtype=float)) for v in values]
    if central:
        cols = [(vals[2 * i] - vals[2 * i + 1]) / (2.0 * step) for i in range(len(vals) // 2)]
    else:
        f0 = np.atleast_1d(np.asarray(f0, dtype=float))
        cols = [(v - f0) / step for v in vals]
    return np.column_stack(cols)


def jacobian(f_many: Callable[[list[np.ndarray]], list], x: np.ndarray, step: float,
             central: bool = True, f0=None) -> np.ndarray:
    """df/dx at x, with ``f_many`` evaluating f at a list of points."""
    return quotients(f_many(points(x, step, central)), step, central, f0)
