"""The paper's track-sensitive Age-of-Information policy: its weights and the policy.

For node k and active FC track j the weight is ``W_kj = α̃_k F_kj`` with

* ``F_kj = Δ_j / σ_kj`` if the FC believes node k sees track j (``VISIBLE``),
* ``F_kj = γ`` if it believes node k does not (``NOT_VISIBLE``),
* ``F_kj = β`` if node k has not been polled since track j began (``UNKNOWN``),

and ``α̃_k = 1`` for an available node (flag A_k raised), ``α`` otherwise. How the C nodes are
then selected from ``W`` is the policy's ``method``: one of the interchangeable solvers of
:mod:`crnsim.policies.solvers` (:data:`METHODS`), whose names this module re-exports
(:func:`solve`, :func:`solve_into`, :func:`enumerable`, :func:`coverage_value`,
:class:`Method`, :data:`METHOD_CODES`).
"""

from __future__ import annotations

import math
from collections import namedtuple
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.errors import ConfigError
from crnsim.policies.base import (
    NOT_VISIBLE,
    VISIBLE,
    BasePolicy,
    BoolArray,
    FloatArray,
    IntArray,
)
from crnsim.policies.compiled import Kernels, Setting, fc_view, no_observe, possible_capacities
from crnsim.policies.solvers import (
    METHOD_CODES,
    METHODS,
    Method,
    _solve,
    coverage_value,
    enumerable,
    solve,
    solve_into,
)

if TYPE_CHECKING:
    from crnsim.policies.base import View
    from crnsim.scenario import Scenario

__all__ = [
    "AGES",
    "INDEX_CODES",
    "INDICES",
    "METHODS",
    "METHOD_CODES",
    "RANGE_MIN",
    "WEIGHTS",
    "AoI",
    "Index",
    "Method",
    "aoi_weights",
    "coverage_value",
    "enumerable",
    "journal",
    "solve",
    "solve_into",
    "weights_into",
]

#: Readings of Δ_j[t] in the AoI weights (see :class:`AoI`).
AGES = ("previous", "incremented")


class Index(IntEnum):
    """The AoI index I_j of the weights (docs/policies.md), as kernel codes."""

    AGE = 0
    AGE_SQUARED = 1
    MAX_WEIGHT = 2
    WHITTLE = 3


#: Names of the indices accepted by :class:`AoI` (``index``).
INDICES = ("age", "age-squared", "max-weight", "whittle")
INDEX_CODES = dict(zip(INDICES, (int(i) for i in Index), strict=True))

#: What divides the index in F_kj (``weight``): σ_kj^b, the variance node k last reported
#: (the paper), or r̂_kj^b, the distance from the FC's estimate of track j to node k (the
#: authors' journal code; needs node positions).
WEIGHTS = ("sigma", "range")
#: r̂_kj is at least this (m), so that a node under its track keeps a finite weight.
RANGE_MIN = 1.0


@njit
def ranges_into(
    visibility: npt.NDArray[np.int8],
    nodes: FloatArray,
    tracks: FloatArray,
    out: FloatArray,
) -> None:
    """r̂_kj = max(‖track j − node k‖, RANGE_MIN) into ``out`` (M, J) where k is believed to
    see j (VISIBLE); NaN elsewhere, as the variances are. ``tracks`` (J, 2) are the FC's
    estimates of the active tracks' positions, ``nodes`` (M, 2) the nodes'."""
    for k in range(out.shape[0]):
        for jj in range(out.shape[1]):
            if visibility[k, jj] == VISIBLE:
                dx = tracks[jj, 0] - nodes[k, 0]
                dy = tracks[jj, 1] - nodes[k, 1]
                out[k, jj] = max(math.sqrt(dx * dx + dy * dy), RANGE_MIN)
            else:
                out[k, jj] = np.nan


@njit
def _miss_probability(n_nodes: int, capacity: int, v: int) -> float:
    """C(M − v, C) / C(M, C): the chance that C nodes drawn at random miss all v nodes."""
    if n_nodes - v < capacity:
        return 0.0
    q = 1.0
    for i in range(capacity):
        q *= (n_nodes - v - i) / (n_nodes - i)
    return q


@njit
def weights_into(
    available: BoolArray,
    ages: FloatArray,
    visibility: npt.NDArray[np.int8],
    variances: FloatArray,
    alpha: float,
    beta: float,
    gamma: float,
    age_offset: float,
    index: int,
    quality: float,
    capacity: int,
    w: FloatArray,
    nw: FloatArray,
) -> None:
    """``W_kj = α̃_k F_kj`` into ``w`` (M, J) and ``α̃_k`` into ``nw`` (M,).

    F_kj = I_j / σ_kj^b if VISIBLE, γ if NOT_VISIBLE, β if UNKNOWN, with b = ``quality``
    and the index I_j of ``index``: Δ_j (+ ``age_offset``), h_j², p_j h_j (h_j + 2) or
    (p_j / 2) h_j (h_j + 2/p_j − 1), where h_j = Δ_j[t − 1] is the age at decision time
    (Kadota et al.'s h_i(k): 1 if the track was refreshed in the previous period) and p_j
    is the chance that ``capacity`` nodes polled uniformly at random include one known to
    see track j.
    """
    m, n_tracks = w.shape
    for k in range(m):
        nw[k] = 1.0 if available[k] else alpha
    for j in range(n_tracks):
        h = ages[j]
        if index == Index.AGE:
            value = ages[j] + age_offset
        elif index == Index.AGE_SQUARED:
            value = h * h
        else:
            v = 0
            for k in range(m):
                if visibility[k, j] == VISIBLE:
                    v += 1
            pj = 1.0 - _miss_probability(m, min(capacity, m), max(v, 1))
            if index == Index.MAX_WEIGHT:
                value = pj * h * (h + 2.0)
            else:
                value = (pj / 2.0) * h * (h + 2.0 / pj - 1.0)
        for k in range(m):
            vis = visibility[k, j]
            if vis == VISIBLE:
                sigma = variances[k, j]
                f = value / (sigma if quality == 1.0 else sigma**quality)
            elif vis == NOT_VISIBLE:
                f = gamma
            else:
                f = beta
            w[k, j] = nw[k] * f


def aoi_weights(
    view: View,
    age_offset: float = 0.0,
    *,
    index: str = "age",
    quality: float = 1.0,
    alpha: float | None = None,
    beta: float | None = None,
    gamma: float | None = None,
    weight: str = "sigma",
) -> tuple[FloatArray, FloatArray]:
    """The track-sensitive AoI weights of a view.

    Parameters
    ----------
    view : View
        The FC's knowledge at the start of the update period.
    age_offset : float
        Added to the view's ages Δ_j[t − 1] before use (1 for the "incremented" reading);
        index ``age`` only.
    index, quality
        The index I_j (:data:`INDICES`) and the exponent b of σ_kj.
    alpha, beta, gamma
        α, β, γ; default: the view's scenario's.
    weight : {"sigma", "range"}
        What the index is divided by (:data:`WEIGHTS`): σ_kj^b, or r̂_kj^b, the distance
        from the FC's estimate of track j to node k (the view must hold both positions).

    Returns
    -------
    weights : (M, J) float
        ``W_kj = α̃_k F_kj``.
    node_weight : (M,) float
        ``α̃_k``: 1 for an available node, α otherwise.
    """
    sc = view.scenario
    w = np.empty((view.n_nodes, view.n_tracks))
    nw = np.empty(view.n_nodes)
    visibility = np.ascontiguousarray(view.visibility, dtype=np.int8)
    if weight == "range":
        if view.node_positions is None or view.track_positions is None:
            raise ConfigError(
                "aoi weight 'range' needs node positions: set layout.kind to 'uniform' or 'fixed'"
            )
        quantity = np.empty((view.n_nodes, view.n_tracks))
        ranges_into(
            visibility,
            np.ascontiguousarray(view.node_positions, dtype=np.float64),
            np.ascontiguousarray(view.track_positions, dtype=np.float64),
            quantity,
        )
    elif weight == "sigma":
        quantity = np.ascontiguousarray(view.variances, dtype=np.float64)
    else:
        raise ConfigError(f"unknown weight {weight!r} for policy 'aoi' (choose from sigma, range)")
    weights_into(
        np.ascontiguousarray(view.available, dtype=np.bool_),
        np.ascontiguousarray(view.ages, dtype=np.float64),
        visibility,
        quantity,
        float(sc.alpha if alpha is None else alpha),
        float(sc.beta if beta is None else beta),
        float(sc.gamma if gamma is None else gamma),
        float(age_offset),
        INDEX_CODES[index],
        float(quality),
        int(view.capacity),
        w,
        nw,
    )
    return w, nw


#: Largest ``quality`` (b): reported variances stay within about [1e-26, 1e172] m² for every
#: scenario in range (variance_scale / Gamma(variance_shape) and the filter's variance), so
#: σ^b stays positive and I_j / σ^b finite (I_j ≤ 1e14, α̃ ≤ 1e6) for b ≤ 4 (docs/policies.md).
QUALITY_MAX = 4.0
#: Range of α, β, γ given as options: the Scenario fields' own range.
WEIGHT_MAX = 1e6


def _finite_or_none(value: object, name: str) -> None:
    if value is None:
        return
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not -WEIGHT_MAX <= value <= WEIGHT_MAX
    ):
        raise ConfigError(
            f"option {name!r} of policy 'aoi' must be a number in [-1e6, 1e6], got {value!r}"
        )


#: The compiled state: (α, β, γ, age offset, index code, b, range weight) (7,), the
#: method's code (1,) and the nodes' positions (M, 2) (zeros unless the weight is range).
State = namedtuple("State", "constants method nodes")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    m = available.shape[0]
    ages, vis, var, _ = fc_view(fc, prm, sn, p, m, False)
    w = np.empty((m, ages.shape[0]))
    nw = np.empty(m)
    c = st.constants
    if c[6] != 0.0:  # the journal's weight: r̂_kj, from the FC's estimates, for σ_kj
        tracks = np.empty((ages.shape[0], 2))
        for jj in range(ages.shape[0]):
            tracks[jj, 0] = fc.state[fc.ids[jj], 0]
            tracks[jj, 1] = fc.state[fc.ids[jj], 1]
        ranges_into(vis, st.nodes, tracks, var)
    weights_into(available, ages, vis, var, c[0], c[1], c[2], c[3], int(c[4]), c[5],
                 out.shape[0], w, nw)  # fmt: skip
    solve_into(st.method[0], w, out.shape[0], nw, out)
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


class AoI(BasePolicy):
    """Track-sensitive Age-of-Information selection (the paper's policy) and its family.

    Parameters
    ----------
    method : str
        How to solve the selection from the weights: one of :data:`METHODS`.
    age : {"previous", "incremented"}
        Which age stands for Δ_j[t] in F_kj = Δ_j[t]/σ_kj (index ``age``), since the
        selection happens before step 8 computes it: ``"previous"`` (default) uses
        Δ_j[t − 1], the age the FC holds; ``"incremented"`` uses Δ_j[t − 1] + 1.
    index : str
        The index I_j (docs/policies.md): ``age`` (the paper), ``age-squared`` (the
        authors' journal code), ``max-weight`` or ``whittle`` (Kadota et al.).
    quality : float
        b, the exponent of σ_kj in F_kj = I_j / σ_kj^b (default 1).
    alpha, beta, gamma : float, optional
        α, β, γ overriding the scenario's.
    weight : {"sigma", "range"}
        What I_j is divided by: σ_kj^b, the variance node k last reported (the paper;
        default), or r̂_kj^b, the distance from the FC's estimate of track j to node k, at
        least :data:`RANGE_MIN` (the authors' journal code; needs node positions, a
        layout other than ``none``).

    Notes
    -----
    Its spec is ``aoi:method=coverage,index=whittle`` (or ``aoi:coverage``). The preset
    ``aoi-journal`` is ``index=age-squared, quality=0.5, alpha=0.1, beta=0.5, gamma=-0.2``.
    All options are validated by :meth:`validate`, when built from a spec and when selecting.
    """

    def __init__(
        self,
        method: str = "greedy-matching",
        age: str = "previous",
        index: str = "age",
        quality: float = 1.0,
        alpha: float | None = None,
        beta: float | None = None,
        gamma: float | None = None,
        weight: str = "sigma",
    ) -> None:
        self.method = method
        self.age = age
        self.index = index
        self.quality = quality
        self.alpha = alpha
        self.beta = beta
        self.gamma = gamma
        self.weight = weight

    @property
    def needs_positions(self) -> bool:
        """Whether this policy needs node positions (the range weight)."""
        return self.weight == "range"

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.endswith("_"))
        return f"AoI({opts})"

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming a bad option."""
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r} (choose from {', '.join(METHODS)})")
        if self.age not in AGES:
            raise ConfigError(
                f"unknown age {self.age!r} for policy 'aoi' (choose from {', '.join(AGES)})"
            )
        if self.index not in INDICES:
            raise ConfigError(
                f"unknown index {self.index!r} for policy 'aoi' (choose from {', '.join(INDICES)})"
            )
        q = self.quality
        if isinstance(q, bool) or not isinstance(q, int | float) or not 0 <= q <= QUALITY_MAX:
            raise ConfigError(
                f"option 'quality' of policy 'aoi' must be a number in [0, {QUALITY_MAX:g}], "
                f"got {q!r}"
            )
        for name in ("alpha", "beta", "gamma"):
            _finite_or_none(getattr(self, name), name)
        if self.weight not in WEIGHTS:
            raise ConfigError(
                f"unknown weight {self.weight!r} for policy 'aoi' (choose from "
                f"{', '.join(WEIGHTS)})"
            )

    def constants(self, scenario: Scenario) -> tuple[float, float, float]:
        """(α, β, γ): the policy's own, else the scenario's."""
        return (
            float(scenario.alpha if self.alpha is None else self.alpha),
            float(scenario.beta if self.beta is None else self.beta),
            float(scenario.gamma if self.gamma is None else self.gamma),
        )

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Select ``view.capacity`` nodes by the AoI weights; ``rng`` is unused.

        Returns
        -------
        (view.capacity,) intp
        """
        self.validate()
        alpha, beta, gamma = self.constants(view.scenario)
        weights, node_weight = aoi_weights(
            view,
            age_offset=1.0 if self.age == "incremented" else 0.0,
            index=self.index,
            quality=float(self.quality),
            alpha=alpha,
            beta=beta,
            gamma=gamma,
            weight=self.weight,
        )
        return _solve(weights, view.capacity, METHOD_CODES[self.method], node_weight)

    def kernels(self, setting: Setting) -> Kernels | None:
        """The compiled form; None (the Python driver) for exact coverage whose C-subsets
        exceed the enumeration limit, which solves an integer program each period."""
        sc = setting.scenario
        if self.method == "coverage" and not all(
            enumerable(sc.n_nodes, c) for c in possible_capacities(sc)
        ):
            return None  # some period's C_t-subsets are too many to enumerate
        self.validate()
        by_range = self.weight == "range"
        if by_range and setting.node_positions is None:
            raise ConfigError(
                "aoi weight 'range' needs node positions: set layout.kind to 'uniform' or 'fixed'"
            )
        constants = np.array([*self.constants(sc), 1.0 if self.age == "incremented" else 0.0,
                              INDEX_CODES[self.index], float(self.quality),
                              float(by_range)])  # fmt: skip
        nodes = (  # a copy of its own: writable, as the kernels are compiled for
            np.array(setting.node_positions, dtype=np.float64)
            if by_range
            else np.zeros((sc.n_nodes, 2))
        )
        state = State(constants, np.array([METHOD_CODES[self.method]], dtype=np.intp), nodes)
        return Kernels(select_kernel, no_observe, state, sc.n_selected, run=run)


def journal(
    method: str = "greedy-matching",
    age: str = "previous",
    index: str = "age-squared",
    quality: float = 1.0 / 2.0,
    alpha: float | None = 0.1,
    beta: float | None = 0.5,
    gamma: float | None = -0.2,
    weight: str = "sigma",
) -> AoI:
    """The preset ``aoi-journal``: :class:`AoI` with the constants of the authors' journal
    code (Howard, Martone, Buehrer, arXiv 2307.12936): a squared age, b = 0.5, α = 0.1,
    β = 0.5, γ = −0.2. Any option may still be given (``aoi-journal:method=coverage``)."""
    return AoI(
        method=method, age=age, index=index, quality=quality, alpha=alpha, beta=beta,
        gamma=gamma, weight=weight,
    )  # fmt: skip
