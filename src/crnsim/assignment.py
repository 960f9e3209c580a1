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
def _assignment(cost: FloatArray) -> IntArray:  # pragma: no cover - compiled
    """Minimum-cost assignment of every row of ``cost`` (r, s), r ≤ s, to a distinct
    column: the shortest-augmenting-path Hungarian algorithm with potentials, O(r² s).
    Returns the column of each row."""
    r, s = cost.shape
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
