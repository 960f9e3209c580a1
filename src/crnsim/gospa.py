"""GOSPA, the metric a policy cannot game (Rahmathullah, García-Fernández, Svensson 2017).

Per update period, between the live targets' true positions X and the FC's active track
estimates Y, with order p, cut-off c and α = 2::

    GOSPA = [ min_γ Σ_{(i,j)∈γ} d(x_i, y_j)^p + (c^p / 2)(|X| + |Y| − 2|γ|) ]^{1/p}

where only pairs closer than c may be assigned. Its parts, in m^p: localisation (Σ d^p of
the assigned pairs), missed (c^p/2 per unassigned target) and false (c^p/2 per unassigned
track). A policy that ignores targets pays for every miss, which the FC-track summaries
(mean error, mean age) do not see.

The optimum is a minimum-cost assignment with cost min(d^p, c^p) per pair (assigning a pair
at d ≥ c costs exactly what leaving both unassigned costs). Pairs closer than c form small
clusters in practice, so the targets and tracks are bucketed on a grid of cell c, the
clusters found with a union-find, and one assignment solved per cluster: the cost stays
near linear in the number of targets, whatever the size of the scene.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.assignment import _assignment
from crnsim.engine.jit import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@njit
def _find(parent: IntArray, a: int) -> int:
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit
def _link_by_grid(x: FloatArray, y: FloatArray, c: float, parent: IntArray) -> None:
    """Union every pair closer than c, finding them through grid buckets of cell c (a pair
    closer than c lies in neighbouring cells)."""
    n, m = x.shape[0], y.shape[0]
    pts = np.empty((n + m, 2))
    pts[:n] = x
    pts[n:] = y
    lo_x, lo_y = pts[:, 0].min(), pts[:, 1].min()
    cell = np.empty((n + m, 2), dtype=np.int64)
    for i in range(n + m):
        cell[i, 0] = math.floor((pts[i, 0] - lo_x) / c)
        cell[i, 1] = math.floor((pts[i, 1] - lo_y) / c)
    width = cell[:, 0].max() + 3
    key = np.empty(n + m, dtype=np.int64)
    for i in range(n + m):
        key[i] = (cell[i, 1] + 1) * width + cell[i, 0] + 1
    order_y = np.argsort(key[n:], kind="mergesort")
    keys_y = key[n:][order_y]
    c2 = c * c
    for i in range(n):
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                k = key[i] + dy * width + dx
                a = np.searchsorted(keys_y, k)
                while a < m and keys_y[a] == k:
                    j = order_y[a]
                    ddx = x[i, 0] - y[j, 0]
                    ddy = x[i, 1] - y[j, 1]
                    if ddx * ddx + ddy * ddy < c2:
                        ra, rb = _find(parent, i), _find(parent, n + j)
                        if ra != rb:
                            parent[ra] = rb
                    a += 1


@njit
def _cluster(
    x: FloatArray, y: FloatArray, xs: IntArray, ys: IntArray, c: float, p: float
) -> tuple[float, int]:
    """The optimal assignment within one cluster: (Σ d^p of pairs closer than c, pairs)."""
    flip = xs.shape[0] > ys.shape[0]
    r, q = (ys, xs) if flip else (xs, ys)
    cost = np.empty((r.shape[0], q.shape[0]))
    for a in range(r.shape[0]):
        for b in range(q.shape[0]):
            i, j = (q[b], r[a]) if flip else (r[a], q[b])
            ddx = x[i, 0] - y[j, 0]
            ddy = x[i, 1] - y[j, 1]
            cost[a, b] = min(math.sqrt(ddx * ddx + ddy * ddy), c) ** p
    col = _assignment(cost)
    loc = 0.0
    pairs = 0
    for a in range(r.shape[0]):
        if cost[a, col[a]] < c**p:
            loc += cost[a, col[a]]
            pairs += 1
    return loc, pairs


@njit
def gospa_parts(
    x: FloatArray, y: FloatArray, c: float, p: float
) -> tuple[float, float, float, int]:
    """(localisation, missed, false, assigned pairs) of GOSPA between X (n, 2) and Y (m, 2).

    The parts are in m^p; GOSPA = (localisation + missed + false)^(1/p).
    """
    return _parts(x, y, c, p, np.empty(4 * (x.shape[0] + y.shape[0]), dtype=np.int64))


@njit
def _parts(
    x: FloatArray, y: FloatArray, c: float, p: float, work: IntArray
) -> tuple[float, float, float, int]:
    """:func:`gospa_parts`, with ``work`` (≥ 4 (n + m) integers) as its scratch space."""
    n, m = x.shape[0], y.shape[0]
    half = c**p / 2.0
    if n == 0 or m == 0:
        return 0.0, half * n, half * m, 0
    nm = n + m
    parent, head, link = work[:nm], work[nm : 2 * nm], work[2 * nm : 3 * nm]
    xs, ys = work[3 * nm : 3 * nm + n], work[3 * nm + n : 4 * nm]
    for i in range(nm):
        parent[i] = i
    if n * m <= 4096:  # small scenes: every pair
        c2 = c * c
        for i in range(n):
            for j in range(m):
                ddx = x[i, 0] - y[j, 0]
                ddy = x[i, 1] - y[j, 1]
                if ddx * ddx + ddy * ddy < c2:
                    ra, rb = _find(parent, i), _find(parent, n + j)
                    if ra != rb:
                        parent[ra] = rb
    else:
        _link_by_grid(x, y, c, parent)
    # Each cluster's members as a list from its root, ascending; clusters by their root.
    for i in range(nm):
        head[i] = -1
    for i in range(nm - 1, -1, -1):
        r = _find(parent, i)
        link[i] = head[r]
        head[r] = i
    loc = 0.0
    assigned = 0
    for r in range(nm):
        v = head[r]
        if v < 0 or link[v] < 0:  # not a root, or a point alone (no pair closer than c)
            continue
        nx = 0
        ny = 0
        while v >= 0:
            if v < n:
                xs[nx] = v
                nx += 1
            else:
                ys[ny] = v - n
                ny += 1
            v = link[v]
        if nx == 1 or ny == 1:  # most clusters: one target and its track(s)
            best = math.inf
            for a in range(nx):
                for b in range(ny):
                    ddx = x[xs[a], 0] - y[ys[b], 0]
                    ddy = x[xs[a], 1] - y[ys[b], 1]
                    best = min(best, ddx * ddx + ddy * ddy)
            loc += math.sqrt(best) ** p
            assigned += 1
        else:
            loc_c, n_c = _cluster(x, y, xs[:nx], ys[:ny], c, p)
            loc += loc_c
            assigned += n_c
    return loc, half * (n - assigned), half * (m - assigned), assigned


@njit
def gospa_per_period(
    period_cpi: IntArray,
    truth: Any,
    track_offsets: IntArray,
    track_pos: FloatArray,
    c: float,
    p: float,
    out: FloatArray,
) -> None:
    """GOSPA of every update period into ``out`` (U, 4): gospa, localisation, missed, false.

    ``truth`` is the ground truth's :class:`~crnsim.targets.Truth` arrays (targets sorted
    by nothing in particular); ``track_offsets`` (U + 1,) delimit each period's rows of
    ``track_pos`` (the FC's active track estimates). Live targets are kept in a running
    set, so the cost is linear in the run's length.
    """
    first, last, rows_start, position = truth.first, truth.last, truth.rows_start, truth.position
    n_targets = first.shape[0]
    by_first = np.argsort(first, kind="mergesort")
    live = np.empty(n_targets, dtype=np.int64)
    most_tracks = 0
    for u in range(period_cpi.shape[0]):
        most_tracks = max(most_tracks, track_offsets[u + 1] - track_offsets[u])
    points = np.empty((n_targets, 2))
    work = np.empty(4 * (n_targets + most_tracks), dtype=np.int64)
    n_live = 0
    nxt = 0
    for u in range(period_cpi.shape[0]):
        cpi = period_cpi[u]
        while nxt < n_targets and first[by_first[nxt]] <= cpi:
            j = by_first[nxt]
            if last[j] >= first[j]:
                live[n_live] = j
                n_live += 1
            nxt += 1
        kept = 0
        for a in range(n_live):
            if last[live[a]] >= cpi:
                live[kept] = live[a]
                kept += 1
        n_live = kept
        x = points[:n_live]
        for a in range(n_live):
            j = live[a]
            row = rows_start[j] + cpi - first[j]
            x[a, 0] = position[row, 0]
            x[a, 1] = position[row, 1]
        y = track_pos[track_offsets[u] : track_offsets[u + 1]]
        loc, missed, false, _ = _parts(x, y, c, p, work)
        out[u, 0] = (loc + missed + false) ** (1.0 / p)
        out[u, 1] = loc
        out[u, 2] = missed
        out[u, 3] = false


def gospa(x: npt.ArrayLike, y: npt.ArrayLike, c: float = 50.0, p: float = 2.0) -> float:
    """GOSPA (α = 2) between point sets ``x`` (n, 2) and ``y`` (m, 2), in metres."""
    xa = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, 2))
    ya = np.ascontiguousarray(np.asarray(y, dtype=np.float64).reshape(-1, 2))
    loc, missed, false, _ = gospa_parts(xa, ya, float(c), float(p))
    return float((loc + missed + false) ** (1.0 / p))
