"""Minimum-cost assignment, compiled: the Hungarian algorithm shared by the AoI solver
``hungarian`` (:mod:`crnsim.policies.solvers`) and the GOSPA metric (:mod:`crnsim.gospa`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@njit
def _assignment(cost: FloatArray) -> IntArray:
    """Minimum-cost assignment of every row of ``cost`` (r, s), r ≤ s, to a distinct
    column: the shortest-augmenting-path Hungarian algorithm with potentials, O(r² s).
    Returns the column of each row. NaN and +∞ costs count as worse, and −∞ as better, than
    every finite one (:func:`_finite`), so the search always ends with distinct columns."""
    r, s = cost.shape
    if not np.all(np.isfinite(cost)):
        cost = _finite(cost)
    u = np.zeros(r + 1)
    v = np.zeros(s + 1)
    p = np.zeros(s + 1, dtype=np.intp)  # p[j]: row (1-based) assigned to column j
    way = np.zeros(s + 1, dtype=np.intp)
    for i in range(1, r + 1):
        p[0] = i
        j0 = 0
        minv = np.full(s + 1, np.inf)
        used = np.zeros(s + 1, dtype=np.bool_)
        while True:
            used[j0] = True
            i0 = p[j0]
            delta = np.inf
            j1 = 0
            for j in range(1, s + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                    if minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            if j1 == 0:  # no finite reduced cost left (NaN or ±inf costs): take the first
                delta = 0.0  # free column, so that the search always ends
                for j in range(1, s + 1):
                    if not used[j]:
                        j1 = j
                        break
            for j in range(s + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    col = np.full(r, -1, dtype=np.intp)
    for j in range(1, s + 1):
        if p[j] > 0:
            col[p[j] - 1] = j - 1
    return col


@njit
def _finite(cost: FloatArray) -> FloatArray:
    """``cost`` with NaN and +∞ replaced by one value above, and −∞ by one below, anything
    an assignment of finite costs can add up to (the potentials stay finite)."""
    lo, hi = 0.0, 0.0
    seen = False
    for x in cost.ravel():
        if np.isfinite(x):
            lo, hi = (x, x) if not seen else (min(lo, x), max(hi, x))
            seen = True
    span = (hi - lo + 1.0) * (cost.shape[0] + 1)
    out = cost.copy()
    for a in range(cost.shape[0]):
        for b in range(cost.shape[1]):
            x = cost[a, b]
            if np.isnan(x) or x == np.inf:
                out[a, b] = hi + span
            elif x == -np.inf:
                out[a, b] = lo - span
    return out
