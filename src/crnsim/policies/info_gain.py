"""``info-gain``: poll the nodes whose reports add the most expected information.

For FC track j with position variance s_j (``View.track_variance``), the expected precision
node k adds is ρ_kj = 1/σ_kj if the FC believes k sees j (VISIBLE), p_o / E[σ] if it does
not know (UNKNOWN; E[σ] = b/(a − 1), the inverse-gamma mean, or the mode b/(a + 1) for
a ≤ 1 where the mean is infinite), 0 if it believes k does not see j; times α for a node
without a flag. The gain of a set K is

    Gain(K) = Σ_j ln(1 + s_j Σ_{k∈K} ρ_kj),

the information (in nats, up to a factor 2) that fusing the reports would add. It is
monotone submodular, so the greedy choice, evaluated lazily, is within 1 − 1/e of the best
set (defined in docs/policies.md). With no FC tracks the nodes are taken by availability, as the AoI
methods do. Ties go to the available node, then to the lowest index.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.policies.base import NOT_VISIBLE, VISIBLE, BasePolicy, BoolArray, FloatArray, IntArray
from crnsim.policies.compiled import Kernels, Setting, fc_view, no_observe
from crnsim.policies.solvers import _fill

if TYPE_CHECKING:
    from crnsim.policies.base import View
    from crnsim.scenario import Scenario


def unknown_precision(scenario: Scenario) -> float:
    """p_o / E[σ]: the expected precision of a node the FC has never polled about a track
    (the sensing component's share of visible pairs over the noise's typical σ)."""
    from crnsim.model.sections import typical_variance

    comps = scenario.components
    return float(comps.sensing.share / typical_variance(comps))


@njit
def _gain(rho: FloatArray, s: FloatArray, acc: FloatArray, k: int) -> float:
    g = 0.0
    for j in range(s.shape[0]):
        if rho[k, j] > 0.0:
            g += math.log1p(s[j] * (acc[j] + rho[k, j])) - math.log1p(s[j] * acc[j])
    return g


@njit
def select_into(
    available: BoolArray,
    visibility: np.ndarray,
    variances: FloatArray,
    s: FloatArray,
    alpha: float,
    unknown: float,
    out: IntArray,
) -> None:
    """Lazy greedy maximisation of Gain(K) into ``out`` (``out.size`` nodes)."""
    m, n_tracks = visibility.shape
    n = out.shape[0]
    nw = np.empty(m)
    for k in range(m):
        nw[k] = 1.0 if available[k] else alpha
    if n_tracks == 0:
        _fill(out, 0, n, nw)
        return
    rho = np.zeros((m, n_tracks))
    for k in range(m):
        for j in range(n_tracks):
            v = visibility[k, j]
            if v == VISIBLE:
                rho[k, j] = nw[k] / variances[k, j]
            elif v != NOT_VISIBLE:
                rho[k, j] = nw[k] * unknown
    acc = np.zeros(n_tracks)
    bound = np.empty(m)
    for k in range(m):
        bound[k] = _gain(rho, s, acc, k)
    fresh = np.ones(m, dtype=np.bool_)  # bound[k] is k's exact gain for the current set
    open_ = np.ones(m, dtype=np.bool_)
    c = 0
    while c < n:
        best = -1
        for k in range(m):
            if open_[k] and (
                best < 0 or bound[k] > bound[best] or (bound[k] == bound[best] and nw[k] > nw[best])
            ):
                best = k
        if not fresh[best]:  # re-evaluate the leader; take it only once its bound is exact
            bound[best] = _gain(rho, s, acc, best)
            fresh[best] = True
            continue
        out[c] = best
        open_[best] = False
        c += 1
        for j in range(n_tracks):
            acc[j] += rho[best, j]
        for k in range(m):
            fresh[k] = False


def gain(view: View, selected: IntArray) -> float:
    """Gain(K) of a set of nodes for a view (for tests and analysis)."""
    sc = view.scenario
    nw = np.where(view.available, 1.0, sc.alpha)
    vis = np.asarray(view.visibility)
    rho = np.where(vis == VISIBLE, 1.0 / np.where(vis == VISIBLE, view.variances, 1.0), 0.0)
    rho = np.where((vis != VISIBLE) & (vis != NOT_VISIBLE), unknown_precision(sc), rho)
    rho = nw[:, None] * rho
    total = rho[np.asarray(selected, dtype=np.intp)].sum(axis=0)
    return float(np.log1p(np.asarray(view.track_variance) * total).sum())


#: The compiled state: (α, p_o / E[σ]) (2,).
State = namedtuple("State", "constants")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    _, vis, var, s_j = fc_view(fc, prm, sn, p, available.shape[0], True)
    select_into(available, vis, var, s_j, st.constants[0], st.constants[1], out)
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


class InfoGain(BasePolicy):
    """Greedy expected-information selection (see the module doc); no hyperparameters."""

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """The lazy greedy choice; ``rng`` is unused.

        Returns
        -------
        (view.capacity,) intp
        """
        sc = view.scenario
        out = np.empty(view.capacity, dtype=np.intp)
        select_into(
            np.ascontiguousarray(view.available, dtype=np.bool_),
            np.ascontiguousarray(view.visibility, dtype=np.int8),
            np.ascontiguousarray(view.variances, dtype=np.float64),
            np.ascontiguousarray(view.track_variance, dtype=np.float64),
            float(sc.alpha),
            unknown_precision(sc),
            out,
        )
        return out

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form."""
        sc = setting.scenario
        state = State(np.array([float(sc.alpha), unknown_precision(sc)]))
        return Kernels(select_kernel, no_observe, state, sc.n_selected, run=run)
