"""The paper's track-sensitive Age-of-Information policy and its interchangeable solvers.

For node k and active FC track j the weight is ``W_kj = α̃_k F_kj`` with

* ``F_kj = Δ_j / σ_kj`` if the FC believes node k sees track j (``VISIBLE``),
* ``F_kj = γ`` if it believes node k does not (``NOT_VISIBLE``),
* ``F_kj = β`` if node k has not been polled since track j began (``UNKNOWN``),

and ``α̃_k = 1`` for an available node (flag A_k raised), ``α`` otherwise. The paper's wording
("a bipartite matching problem", "the minimum-variance estimate of the oldest tracks") admits
several readings; :func:`solve` implements each as a ``method``:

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
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from crnsim.errors import ConfigError
from crnsim.policies.base import NOT_VISIBLE, VISIBLE, FloatArray, IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View

#: Names of the solver methods accepted by :func:`solve` and :class:`AoI`.
METHODS = ("greedy-matching", "hungarian", "coverage", "coverage-greedy", "additive")

#: Exact coverage enumerates all C-subsets when there are at most this many ...
_MAX_COMBINATIONS = 20_000
#: ... and the enumeration touches at most this many matrix entries; otherwise it uses MILP.
_MAX_ENUMERATION_WORK = 5_000_000


#: Readings of Δ_j[t] in the AoI weights (see :class:`AoI`).
AGES = ("previous", "incremented")


def aoi_weights(view: View, age_offset: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """The track-sensitive AoI weights of a view.

    Parameters
    ----------
    view : View
        The FC's knowledge at the start of the update period; α, β, γ are read from
        ``view.scenario``.
    age_offset : float
        Added to the view's ages Δ_j[t − 1] before use (1 for the "incremented" reading).

    Returns
    -------
    weights : (M, J) float
        ``W_kj = α̃_k F_kj``.
    node_weight : (M,) float
        ``α̃_k``: 1 for an available node, α otherwise.
    """
    sc = view.scenario
    vis = np.asarray(view.visibility)
    # Variances are NaN unless VISIBLE, so Δ/σ is NaN exactly where the other cases apply.
    ages = np.asarray(view.ages, dtype=np.float64)
    if age_offset:
        ages = ages + age_offset
    fresh = ages / np.asarray(view.variances, dtype=np.float64)
    unseen = np.where(vis == NOT_VISIBLE, sc.gamma, sc.beta)
    node_weight = np.where(np.asarray(view.available, dtype=bool), 1.0, sc.alpha)
    weights = node_weight[:, None] * np.where(vis == VISIBLE, fresh, unseen)
    return weights, node_weight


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
    return _solve(w, int(capacity), method, nw)


def _solve(w: FloatArray, capacity: int, method: str, nw: FloatArray) -> IntArray:
    """:func:`solve` on validated arguments (w finite (M, J), nw (M,), method known)."""
    n = min(capacity, w.shape[0])
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    if w.shape[1] == 0:
        return _priority(nw)[:n]
    return _SOLVERS[method](w, n, nw)


# --- helpers ------------------------------------------------------------------------------
def _priority(node_weight: FloatArray) -> IntArray:
    """All nodes by node weight descending, then lowest index: (M,) intp."""
    return np.argsort(-node_weight, kind="stable").astype(np.intp)


def _fill(chosen: list[int], n: int, node_weight: FloatArray) -> IntArray:
    """``chosen`` followed by the best other nodes by :func:`_priority`, ``n`` in all."""
    if len(chosen) >= n:
        return np.asarray(chosen[:n], dtype=np.intp)
    order = _priority(node_weight)
    free = np.ones(node_weight.shape[0], dtype=bool)
    free[chosen] = False
    rest = order[free[order]][: n - len(chosen)]
    return np.concatenate([np.asarray(chosen, dtype=np.intp), rest]).astype(np.intp)


def _best(score: FloatArray, node_weight: FloatArray, open_: npt.NDArray[np.bool_]) -> int:
    """Index of the open node with the largest score; ties by node weight, then index."""
    s = np.where(open_, score, -np.inf)
    tied = open_ & (s == s.max())
    return int(np.argmax(np.where(tied, node_weight, -np.inf)))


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


# --- methods: each takes (W (M, J), n with 1 <= n <= M, node_weight (M,)), J >= 1 ----------
def _greedy_matching(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    n_tracks = w.shape[1]
    left = w.copy()
    chosen: list[int] = []
    for _ in range(min(n, n_tracks)):
        k, j = divmod(int(np.argmax(left)), n_tracks)  # row-major first among ties
        chosen.append(k)
        left[k, :] = -np.inf
        left[:, j] = -np.inf
    return _fill(chosen, n, nw)


def _hungarian(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    from scipy import optimize  # imported here: it is slow to import and rarely needed

    rows, cols = optimize.linear_sum_assignment(w, maximize=True)
    rows = np.asarray(rows, dtype=np.intp)
    assigned = w[rows, np.asarray(cols)]
    # lexsort: last key is primary; stable, so equal keys keep ascending row order
    ranked = rows[np.lexsort((-nw[rows], -assigned))]
    return _fill(ranked[:n].tolist(), n, nw)


def _additive(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    return np.lexsort((-nw, -w.sum(axis=1)))[:n].astype(np.intp)


def _coverage_greedy(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    open_ = np.ones(w.shape[0], dtype=bool)
    # f(∅) contributes nothing, so the first gain is the row sum
    k = _best(w.sum(axis=1), nw, open_)
    chosen = [k]
    open_[k] = False
    best = w[k].copy()  # (J,) the credited weight of each track so far
    for _ in range(n - 1):
        gain = np.maximum(w - best, 0.0).sum(axis=1)
        k = _best(gain, nw, open_)
        chosen.append(k)
        open_[k] = False
        best = np.maximum(best, w[k])
    return np.asarray(chosen, dtype=np.intp)


def _coverage(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    n_nodes, n_tracks = w.shape
    count = math.comb(n_nodes, n)
    if count <= _MAX_COMBINATIONS and count * n * n_tracks <= _MAX_ENUMERATION_WORK:
        return _coverage_enumerate(w, n, nw)
    return _coverage_milp(w, n, nw)


@lru_cache(maxsize=64)
def _combinations(n_nodes: int, n: int) -> IntArray:
    """All n-subsets of range(n_nodes) in lexicographic order: (comb(M, n), n) intp."""
    combos = np.array(list(itertools.combinations(range(n_nodes), n)), dtype=np.intp)
    combos.flags.writeable = False
    return combos


def _coverage_enumerate(w: FloatArray, n: int, nw: FloatArray) -> IntArray:
    """Exact coverage by enumerating every n-subset.

    Ties in the objective go to the larger Σ node weight, then to the lexicographically
    smallest subset.
    """
    combos = _combinations(w.shape[0], n)
    best = w[combos[:, 0]]  # (n_combos, J); a loop over the n picks, not over tracks
    for i in range(1, n):
        best = np.maximum(best, w[combos[:, i]])
    value = best.sum(axis=1)
    top = value == value.max()
    # sort before summing: subsets with equal node-weight multisets get bit-equal sums
    total_nw = np.where(top, np.sort(nw[combos], axis=1).sum(axis=1), -np.inf)
    return combos[int(np.argmax(total_nw))].copy()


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
    rank[_priority(nw)] = np.arange(n_nodes)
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


_SOLVERS = {
    "greedy-matching": _greedy_matching,
    "hungarian": _hungarian,
    "coverage": _coverage,
    "coverage-greedy": _coverage_greedy,
    "additive": _additive,
}


class AoI:
    """Track-sensitive Age-of-Information selection (the paper's policy).

    Parameters
    ----------
    method : str
        How to solve the selection from the weights: one of :data:`METHODS`. Validated
        when selecting (and by :func:`crnsim.policies.make_policy`).
    age : {"previous", "incremented"}
        Which age stands for Δ_j[t] in F_kj = Δ_j[t]/σ_kj, since the selection happens
        before step 8 computes it: ``"previous"`` (default) uses Δ_j[t − 1], the age the FC
        holds; ``"incremented"`` uses Δ_j[t − 1] + 1, the age the track reaches at t if it
        is not updated.
    """

    def __init__(self, method: str = "greedy-matching", age: str = "previous") -> None:
        self.method = method
        self.age = age

    def __repr__(self) -> str:
        return f"AoI(method={self.method!r}, age={self.age!r})"

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Select ``view.capacity`` nodes by the AoI weights; ``rng`` is unused.

        Returns
        -------
        (view.capacity,) intp
        """
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r} (choose from {', '.join(METHODS)})")
        if self.age not in AGES:
            raise ConfigError(f"unknown age {self.age!r} (choose from {', '.join(AGES)})")
        weights, node_weight = aoi_weights(
            view, age_offset=1.0 if self.age == "incremented" else 0.0
        )
        return _solve(weights, view.capacity, self.method, node_weight)
