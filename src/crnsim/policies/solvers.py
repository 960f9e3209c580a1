"""The AoI policy's interchangeable solvers: select C nodes from a weight matrix.

Each solver takes ``W_kj`` (nodes × tracks, the value of node k's report of track j; see
:mod:`crnsim.policies.aoi` for the AoI weights) and returns C distinct nodes. The paper's
wording ("a bipartite matching problem", "the minimum-variance estimate of the oldest tracks")
admits several readings; :func:`solve` implements each as a ``method``:

``greedy-matching`` (default, the authors' public code)
    Repeatedly take the largest remaining ``W_kj``, select node k, delete row k and column j.
``hungarian``
    A maximum-weight assignment of nodes to tracks, then the C nodes with the largest
    assigned weight.
``coverage``
    Exactly maximise ``f(K) = Σ_j max_{k∈K} W_kj`` over ``|K| = C``.
``coverage-greedy``
    Greedy maximisation of the same ``f``; within ``1 − 1/e`` of the optimum when ``W ≥ 0``.
``additive``
    The literal ``Σ_{k∈K} Σ_j W_kj``: the C largest row sums.

Tie rule, everywhere: ties go to the lowest node index; where a node weight (α̃) is given,
"fill" steps and ties rank nodes by node weight descending (available nodes first), then by
lowest index. With no tracks (``J == 0``) every method selects by node weight, then index.

The solvers are compiled (:func:`solve_into`, which the engine calls); exact coverage above
the enumeration limit solves an integer program in Python. ``hungarian`` uses the assignment
of :mod:`crnsim.assignment`; the fill step (``_fill``) also serves other policies.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from crnsim.assignment import _assignment
from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.policies.base import BoolArray, FloatArray, IntArray

#: Names of the solver methods accepted by :func:`solve` and :class:`AoI`.
METHODS = ("greedy-matching", "hungarian", "coverage", "coverage-greedy", "additive")

#: Exact coverage enumerates all C-subsets when there are at most this many; otherwise it
#: solves an integer program (scipy's HiGHS), in Python.
_MAX_COMBINATIONS = 20_000


class Method(IntEnum):
    """The solver methods, as the codes the compiled kernels take."""

    GREEDY_MATCHING = 0
    HUNGARIAN = 1
    COVERAGE = 2
    COVERAGE_GREEDY = 3
    ADDITIVE = 4


#: Method name -> code.
METHOD_CODES = dict(zip(METHODS, (int(m) for m in Method), strict=True))


def solve(
    weights: npt.ArrayLike,
    capacity: int,
    method: str = "greedy-matching",
    node_weight: npt.ArrayLike | None = None,
) -> IntArray:
    """Select nodes from a weight matrix by one of the :data:`METHODS`.

    Parameters
    ----------
    weights : (M, J) float
        ``W_kj``, the value of node k's report of track j; entries may be negative.
    capacity : int
        C; exactly ``min(C, M)`` nodes are returned.
    method : str
        One of :data:`METHODS`; see the module doc.
    node_weight : (M,) float, optional
        α̃_k, used to fill picks a method leaves open and to break ties (larger first).
        Default: all equal, so ties go to the lowest index.

    Returns
    -------
    (min(C, M),) intp
        Distinct node indices, in the order the method picked them (``coverage``: ascending).

    Raises
    ------
    ConfigError
        If ``method`` is unknown.
    ValueError
        If ``weights`` is not 2-D or not finite, ``node_weight`` has the wrong length, or
        ``capacity`` is negative.

    Examples
    --------
    >>> import numpy as np
    >>> from crnsim.policies.solvers import solve
    >>> weights = np.array([[3.0, 0.0], [2.0, 2.5], [0.0, 1.0]])  # 3 nodes, 2 tracks
    >>> solve(weights, capacity=2, method="coverage").tolist()
    [0, 1]
    """
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2:
        raise ValueError(f"weights must be a 2-D (nodes, tracks) array, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("weights must be finite")
    n_nodes, _n_tracks = w.shape
    if node_weight is None:
        nw = np.zeros(n_nodes)
    else:
        nw = np.asarray(node_weight, dtype=np.float64)
        if nw.shape != (n_nodes,):
            raise ValueError(f"node_weight must have shape ({n_nodes},), got {nw.shape}")
    if int(capacity) < 0:
        raise ValueError(f"capacity must be >= 0, got {capacity}")
    return _solve(
        np.ascontiguousarray(w), int(capacity), METHOD_CODES[method], np.ascontiguousarray(nw)
    )


def _solve(w: FloatArray, capacity: int, code: int, nw: FloatArray) -> IntArray:
    """:func:`solve` on validated arguments; exact coverage above the enumeration limit
    goes to the integer program (Python, scipy)."""
    n = min(capacity, w.shape[0])
    out = np.zeros(n, dtype=np.intp)
    if not solve_into(code, w, n, nw, out):
        out = _coverage_milp(w, n, nw)
    return out


def enumerable(n_nodes: int, capacity: int) -> bool:
    """Whether exact coverage enumerates the subsets (else it solves an integer program)."""
    return math.comb(n_nodes, min(capacity, n_nodes)) <= _MAX_COMBINATIONS


# --- the compiled solvers: each takes (W (M, J), n with 1 <= n <= M, node_weight (M,)) ----
@njit
def solve_into(code: int, w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> bool:
    """Select ``n`` nodes into ``out`` by method ``code``; False if exact coverage needs
    the integer program (more than the enumeration limit of subsets)."""
    if n == 0:
        return True
    if w.shape[1] == 0:
        _fill(out, 0, n, nw)
        return True
    if code == Method.GREEDY_MATCHING:
        _greedy_matching(w, n, nw, out)
    elif code == Method.HUNGARIAN:
        _hungarian(w, n, nw, out)
    elif code == Method.COVERAGE:
        if _n_combinations(w.shape[0], n) > _MAX_COMBINATIONS:
            return False
        _coverage_enumerate(w, n, nw, out)
    elif code == Method.COVERAGE_GREEDY:
        _coverage_greedy(w, n, nw, out)
    else:
        _additive(w, n, nw, out)
    return True


@njit
def _n_combinations(m: int, n: int) -> int:
    """C(m, n), or some number above the enumeration limit once it passes it."""
    total = 1
    for i in range(n):
        total = total * (m - i) // (i + 1)
        if total > 10 * _MAX_COMBINATIONS * (i + 1):
            return total
    return total


@njit
def _fill(out: IntArray, n_chosen: int, n: int, nw: FloatArray) -> None:
    """Complete ``out[:n_chosen]`` to ``n`` nodes with the others by node weight
    descending, then lowest index."""
    m = nw.shape[0]
    taken = np.zeros(m, dtype=np.bool_)
    for c in range(n_chosen):
        taken[out[c]] = True
    order = np.argsort(-nw, kind="mergesort")
    c = n_chosen
    for r in range(m):
        if c >= n:
            break
        k = order[r]
        if not taken[k]:
            out[c] = k
            c += 1


@njit
def _greedy_matching(w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> None:
    """Repeatedly the largest remaining W_kj (row-major first among ties); delete its row
    and column; fill by node weight. Entries that are NaN or −∞ are never picked: when only
    such entries remain, the rest is filled by node weight (no node twice)."""
    m, n_tracks = w.shape
    row_gone = np.zeros(m, dtype=np.bool_)
    col_gone = np.zeros(n_tracks, dtype=np.bool_)
    n_pick = min(n, n_tracks)
    chosen = 0
    for _ in range(n_pick):
        best = -np.inf
        bk, bj = -1, -1
        for k in range(m):
            if row_gone[k]:
                continue
            for j in range(n_tracks):
                if w[k, j] > best and not col_gone[j]:
                    best = w[k, j]
                    bk, bj = k, j
        if bk < 0:
            break
        out[chosen] = bk
        chosen += 1
        row_gone[bk] = True
        col_gone[bj] = True
    _fill(out, chosen, n, nw)


@njit
def _hungarian(w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> None:
    """A maximum-weight assignment of nodes to tracks, then the n nodes with the largest
    assigned weight (ties by node weight, then lowest index); fill by node weight."""
    m, n_tracks = w.shape
    if m <= n_tracks:
        col = _assignment(-w)
        rows = np.arange(m)
        assigned = np.empty(m)
        for k in range(m):
            assigned[k] = w[k, col[k]]
    else:
        node = _assignment(-w.T.copy())  # each track to a distinct node
        order = np.argsort(node, kind="mergesort")
        rows = node[order]
        assigned = np.empty(n_tracks)
        for i in range(n_tracks):
            assigned[i] = w[rows[i], order[i]]
    n_rows = rows.shape[0]
    taken = np.zeros(n_rows, dtype=np.bool_)
    n_pick = min(n, n_rows)
    for c in range(n_pick):
        best = -1
        for i in range(n_rows):
            if taken[i]:
                continue
            if (
                best < 0
                or assigned[i] > assigned[best]
                or (assigned[i] == assigned[best] and nw[rows[i]] > nw[rows[best]])
            ):
                best = i
        taken[best] = True
        out[c] = rows[best]
    _fill(out, n_pick, n, nw)


@njit
def _top(
    score: FloatArray, nw: FloatArray, open_: BoolArray, n: int, out: IntArray, at: int
) -> None:
    """The ``n`` open nodes with the largest score (ties by node weight, then lowest
    index) into ``out[at:]``, closing them."""
    for c in range(n):
        best = -1
        for k in range(score.shape[0]):
            if not open_[k]:
                continue
            if best < 0 or score[k] > score[best] or (score[k] == score[best] and nw[k] > nw[best]):
                best = k
        open_[best] = False
        out[at + c] = best


@njit
def _additive(w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> None:
    """The n largest row sums; ties by node weight, then lowest index."""
    m = w.shape[0]
    total = np.zeros(m)
    for k in range(m):
        for j in range(w.shape[1]):
            total[k] += w[k, j]
    _top(total, nw, np.ones(m, dtype=np.bool_), n, out, 0)


@njit
def _coverage_greedy(w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> None:
    """Greedy maximisation of f(K) = Σ_j max_{k∈K} W_kj (first pick: the largest row
    sum, since f(∅) contributes nothing)."""
    m, n_tracks = w.shape
    open_ = np.ones(m, dtype=np.bool_)
    gain = np.zeros(m)
    best = np.zeros(n_tracks)
    for c in range(n):
        for k in range(m):
            g = 0.0
            for j in range(n_tracks):
                if c == 0:
                    g += w[k, j]
                elif w[k, j] > best[j]:
                    g += w[k, j] - best[j]
            gain[k] = g
        _top(gain, nw, open_, 1, out, c)
        k = out[c]
        for j in range(n_tracks):
            if c == 0 or w[k, j] > best[j]:
                best[j] = w[k, j]


@njit
def _coverage_enumerate(w: FloatArray, n: int, nw: FloatArray, out: IntArray) -> None:
    """Exact coverage by enumerating every n-subset in lexicographic order.

    Ties in the objective go to the larger Σ node weight, then to the lexicographically
    smallest subset.
    """
    m, n_tracks = w.shape
    idx = np.arange(n)
    best_value = -np.inf
    best_nw = -np.inf
    picked = np.empty(n)
    while True:
        value = 0.0
        for j in range(n_tracks):
            top = w[idx[0], j]
            for c in range(1, n):
                if w[idx[c], j] > top:
                    top = w[idx[c], j]
            value += top
        if value >= best_value:
            for c in range(n):
                picked[c] = nw[idx[c]]
            total = np.sort(picked).sum()  # sorted: equal multisets give equal sums
            if value > best_value or total > best_nw:
                best_value = value
                best_nw = total
                for c in range(n):
                    out[c] = idx[c]
        i = n - 1  # the next subset
        while i >= 0 and idx[i] == m - n + i:
            i -= 1
        if i < 0:
            break
        idx[i] += 1
        for c in range(i + 1, n):
            idx[c] = idx[c - 1] + 1


def coverage_value(weights: FloatArray, selected: npt.ArrayLike) -> float:
    """``f(K) = Σ_j max_{k∈K} W_kj``; 0 for an empty K or no tracks.

    Parameters
    ----------
    weights : (M, J) float
    selected : (C,) int
    """
    k = np.asarray(selected, dtype=np.intp)
    w = np.asarray(weights, dtype=np.float64)
    if k.size == 0 or w.shape[1] == 0:
        return 0.0
    return float(w[k].max(axis=0).sum())


def _coverage_milp(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    """Exact coverage as an integer program (HiGHS via :func:`scipy.optimize.milp`).

    Variables: binary ``y_k`` (node k selected) and continuous ``z_kj ∈ [0, 1]`` (track j
    credited to node k), with ``Σ_k z_kj = 1`` for every j, ``z_kj ≤ y_k`` and ``Σ_k y_k = n``;
    maximise ``Σ W_kj z_kj``. For fixed y the best z credits each track to its best selected
    node, so the optimum is ``max f``.

    For determinism among equal-objective subsets, ``y_k`` gets a tiny bonus decreasing with
    node k's rank in the node-weight-then-index order: ``ε (M − rank_k) / M`` with
    ``ε = 1e-6 · max(1, max|W|)``, about the solver's own tolerance. So the answer is optimal
    to within ``n ε``, and among tied subsets it leans, like the enumeration, toward larger
    node weights and lower indices, without being guaranteed to pick the same one.
    """
    from scipy import optimize, sparse

    n_nodes, n_tracks = w.shape
    n_z = n_nodes * n_tracks
    rank = np.empty(n_nodes)
    rank[np.argsort(-nw, kind="stable")] = np.arange(n_nodes)
    eps = 1e-6 * max(1.0, float(np.abs(w).max()))
    bonus = eps * (n_nodes - rank) / n_nodes
    cost = -np.concatenate([bonus, w.ravel()])  # z is row-major: z[k * J + j]

    eye_j = sparse.identity(n_tracks, format="csr")
    one_per_track = sparse.hstack(
        [sparse.csr_matrix((n_tracks, n_nodes)), sparse.hstack([eye_j] * n_nodes)]
    )
    # z_kj - y_k <= 0
    y_part = sparse.kron(sparse.identity(n_nodes), np.ones((n_tracks, 1)))
    below_y = sparse.hstack([-y_part, sparse.identity(n_z)])
    pick_n = sparse.hstack([np.ones((1, n_nodes)), sparse.csr_matrix((1, n_z))])
    constraints = [
        optimize.LinearConstraint(one_per_track.tocsr(), 1.0, 1.0),
        optimize.LinearConstraint(below_y.tocsr(), -np.inf, 0.0),
        optimize.LinearConstraint(pick_n.tocsr(), n, n),
    ]
    integrality = np.concatenate([np.ones(n_nodes), np.zeros(n_z)])
    res = optimize.milp(
        cost,
        constraints=constraints,
        integrality=integrality,
        bounds=optimize.Bounds(0.0, 1.0),
        options={"mip_rel_gap": 0.0},
    )
    if res.x is None:  # pragma: no cover - the program is always feasible (n <= M, J >= 1)
        raise RuntimeError(f"coverage MILP failed: {res.message}")
    y = np.asarray(res.x[:n_nodes])
    chosen = np.sort(np.argsort(-y, kind="stable")[:n]).astype(np.intp)
    return chosen
