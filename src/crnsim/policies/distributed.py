"""Distributed updating (docs/policies.md; Howard, Martone, Buehrer, arXiv 2307.12936).

The fusion center does not select: in each update period every node decides for itself
whether to push its report, and the nodes that push form K[t]; steps 3–8 of Algorithm 2 run
on them unchanged. Each node may push δ = C/M reports per update period on average, so the
mean load is C, what the centralised policies get. The FC broadcasts its track estimates
after every period (the downlink is free).

* ``dist-random``: each node pushes with probability δ, independently.
* ``aoii`` (Age of Incorrect Information): node k counts, per track j it holds, the
  consecutive periods s_kj in which the FC is wrong about j (no track j, or ‖node k's
  estimate − the FC's‖ > d_I). It pushes when max_j s_kj ≥ 1 and max_j s_kj + U ≥ θ_k,
  U ~ U[0, 1), where θ_k is the λ_k-quantile of the node's own scores max_j s_kj + U of
  its recent periods: a threshold fitted to the node's statistics, set from the budget
  before the first period (λ_k = 1 − δ: push in the top δ of one's periods) and adapted
  after each, λ_k ← max(0, λ_k + η (x_k − δ)), x_k = 1 if the FC took its push, η = 0.2.
  So each node spends δ from the first period on.

Overflow (``overflow``): ``accept`` (default) — the FC takes every push, the load varies
around C; ``cap`` — the FC keeps C pushes chosen uniformly at random, the others count as
not sent, and when fewer than C push it polls the shortfall uniformly at random among the
others, as ``random`` would: the load is C in every period. Both run only as compiled
kernels: a node's decision uses node-side information
(its own tracks, the FC's broadcast) that no View carries, so they have no
``select(view, rng)``.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.errors import ConfigError
from crnsim.policies.base import FloatArray, IntArray, KernelPolicy
from crnsim.policies.compiled import Kernels, Setting, no_observe

OVERFLOWS = ("accept", "cap")


@njit
def random_into(u: FloatArray, delta: float, out: IntArray) -> int:
    """Nodes whose uniform is below δ into ``out``, ascending; returns how many."""
    n = 0
    for k in range(u.shape[0]):
        if u[k] < delta:
            out[n] = k
            n += 1
    return n


#: Columns of a node's row in the AoII state (:func:`new_state`): λ_k, then the weight of
#: the periods seen, then the histogram of max_j s_kj (the last bin holds every larger value).
LEVEL, SEEN, HIST = 0, 1, 2

#: Bins of the histogram of max_j s_kj (values past the last bin share it).
HIST_BINS = 256

#: Weight a period's score keeps in the histogram after each later period: the node ranks
#: its score among those of about its last 50 periods (the budget's deficit corrects the
#: rest through λ_k).
KEEP = 1.0 - 1.0 / 50.0


def new_state(n_nodes: int, delta: float, bins: int = HIST_BINS) -> FloatArray:
    """AoII's per-node state before the first period, (M, 2 + ``bins``): the quantile level
    λ_k = 1 − δ (push in the top δ of one's own periods: the budget), no periods seen."""
    state = np.zeros((n_nodes, HIST + bins))
    state[:, LEVEL] = 1.0 - delta
    return state


@njit
def worst_into(
    fc: Any, sn: Any, p: int, wrong_for: FloatArray, threshold: float, worst: FloatArray
) -> None:
    """max_j s_kj of every node into ``worst`` (M,); ``wrong_for`` (P,) is s_kj per node
    track, updated in place.

    Period ``p``'s snapshot rows of ``sn`` are the tracks the nodes hold now; ``fc`` holds
    the broadcast estimates. The FC is wrong about a track when it has no track of that id,
    or its estimate is farther than d_I (``threshold``) from the node's.
    """
    lo, hi = sn.offsets[p], sn.offsets[p + 1]
    snap_track, snap_state, node_of, target_of = sn.track, sn.state, sn.node_of, sn.target_of
    worst[:] = 0.0
    for r in range(lo, hi):
        t = snap_track[r]
        j = target_of[t]
        wrong = not fc.active[j]
        if not wrong:
            dx = snap_state[r, 0] - fc.state[j, 0]
            dy = snap_state[r, 1] - fc.state[j, 1]
            wrong = math.sqrt(dx * dx + dy * dy) > threshold
        wrong_for[t] = wrong_for[t] + 1.0 if wrong else 0.0
        k = node_of[t]
        if wrong_for[t] > worst[k]:
            worst[k] = wrong_for[t]


@njit
def percentile(row: FloatArray, score: float) -> float:
    """Where ``score`` = max_j s_kj + U falls among the node's own scores so far, itself
    included: (periods below + U · (periods at the same max_j s_kj, this one too)) / (seen +
    1), in [0, 1). ``row`` is the node's row of the AoII state."""
    w = math.floor(score)
    b = min(int(w), row.shape[0] - HIST - 1)
    below = 0.0
    for i in range(b):
        below += row[HIST + i]
    return (below + (score - w) * (row[HIST + b] + 1.0)) / (row[SEEN] + 1.0)


@njit
def aoii_into(worst: FloatArray, state: FloatArray, u: FloatArray, out: IntArray) -> int:
    """The nodes that push this period into ``out``, ascending; returns how many.

    Node k pushes when max_j s_kj ≥ 1 and max_j s_kj + U ≥ θ_k, with θ_k the λ_k-quantile
    of its own scores so far (:func:`percentile` ≥ λ_k); then the period's max_j s_kj joins
    its histogram. ``worst`` (M,) is max_j s_kj, ``state`` (M, 2 + bins) the AoII state
    (:func:`new_state`), ``u`` (M,) the period's uniforms U.
    """
    n = 0
    last = state.shape[1] - HIST - 1
    for k in range(worst.shape[0]):
        if worst[k] >= 1.0 and percentile(state[k], worst[k] + u[k]) >= state[k, LEVEL]:
            out[n] = k
            n += 1
        for i in range(HIST, state.shape[1]):  # older periods weigh less: the recent ones count
            state[k, i] *= KEEP
        state[k, HIST + min(int(worst[k]), last)] += 1.0
        state[k, SEEN] = state[k, SEEN] * KEEP + 1.0
    return n


@njit
def cap_into(out: IntArray, n: int, capacity: int, u: FloatArray) -> int:
    """Exactly ``capacity`` nodes into ``out``, ascending; returns ``capacity``.

    Of the ``n`` pushes in ``out[:n]``, keep ``capacity`` chosen uniformly at random (those
    with the smallest uniforms ``u`` (M,)); when fewer pushed, the FC polls the shortfall,
    uniformly at random among the nodes that did not push (again by the smallest ``u``), as
    ``random`` would. So the load is C in every period.
    """
    m = u.shape[0]
    pushed = np.zeros(m, dtype=np.bool_)
    for c in range(n):
        pushed[out[c]] = True
    key = np.empty(m)
    for k in range(m):  # pushes first, each group in the order of its uniforms
        key[k] = u[k] if pushed[k] else 1.0 + u[k]
    keep = np.sort(np.argsort(key, kind="mergesort")[:capacity])
    for c in range(capacity):
        out[c] = keep[c]
    return capacity


@njit
def adapt(state: FloatArray, x: FloatArray, delta: float, eta: float) -> None:
    """λ_k ← max(0, λ_k + η (x_k − δ)) for every node; ``x`` (M,) is 1 where the FC took
    node k's push, else 0. (Past 1, no score reaches λ_k: the node waits until it is back
    within its budget, and λ_k − λ_k[0] stays η times its pushes beyond the budget.)"""
    for k in range(state.shape[0]):
        state[k, LEVEL] = max(0.0, state[k, LEVEL] + eta * (x[k] - delta))


#: The compiled state: (δ, η, 1.0 if cap, C, d_I) (5,); the per-node state (M, ·) of
#: :func:`new_state` (AoII's λ_k and score histogram; no columns used by ``dist-random``);
#: s_kj per node track (P,); the block's uniforms (periods, 2M): per node whether to push,
#: then its place under a cap.
State = namedtuple("State", "constants nodes wrong_for uniforms")
DELTA, ETA, CAP, CAPACITY, THRESHOLD = range(5)


@njit
def _capped(st: Any, p: int, n: int, out: IntArray) -> int:
    if st.constants[CAP] != 0.0:
        m = st.nodes.shape[0]
        return cap_into(out, n, int(st.constants[CAPACITY]), st.uniforms[p, m:])
    return n


@njit
def random_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    m = available.shape[0]
    return _capped(st, p, random_into(st.uniforms[p, :m], st.constants[DELTA], out), out)


@njit
def aoii_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                out: IntArray) -> int:  # fmt: skip
    """The nodes that push (capped and topped up to C under ``cap``) into ``out``; then
    each node's level adapts to whether the FC took its push (a node the FC polled to fill
    the shortfall did not push: x_k = 0)."""
    m = available.shape[0]
    worst = np.empty(m)
    worst_into(fc, sn, p, st.wrong_for, st.constants[THRESHOLD], worst)
    n = aoii_into(worst, st.nodes, st.uniforms[p, :m], out)
    pushed = np.zeros(m)
    for c in range(n):
        pushed[out[c]] = 1.0
    n = _capped(st, p, n, out)
    x = np.zeros(m)
    for c in range(n):
        x[out[c]] = pushed[out[c]]
    adapt(st.nodes, x, st.constants[DELTA], st.constants[ETA])
    return n


@njit
def run_random(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
               status: Any) -> int:  # fmt: skip
    return run_periods(random_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


@njit
def run_aoii(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
             status: Any) -> int:  # fmt: skip
    return run_periods(aoii_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


def draw_block(st: Any, rng: np.random.Generator, n_periods: int) -> Any:
    """The block's uniforms, (periods, 2M), from the policy stream."""
    return st._replace(uniforms=rng.random((n_periods, 2 * st.nodes.shape[0])))


class _Distributed(KernelPolicy):
    """What the distributed policies share: the overflow rule and the compiled state."""

    #: The FC does not select; nodes push: K[t] varies in size (the engine reads this).
    distributed = True

    def __init__(self, overflow: str = "accept") -> None:
        self.overflow = overflow

    def validate(self) -> None:
        if self.overflow not in OVERFLOWS:
            raise ConfigError(
                f"unknown overflow {self.overflow!r} (choose from {', '.join(OVERFLOWS)})"
            )

    def _state(self, setting: Setting, eta: float, n_tracks: int, bins: int) -> Any:
        self.validate()
        sc = setting.scenario
        m = sc.n_nodes
        delta = sc.n_selected / m
        constants = np.array([delta, eta, 1.0 if self.overflow == "cap" else 0.0,
                              sc.n_selected, sc.flag_threshold])  # fmt: skip
        return State(constants, new_state(m, delta, bins), np.zeros(n_tracks),
                     np.zeros((0, 2 * m)))  # fmt: skip


class DistRandom(_Distributed):
    """Each node pushes with probability δ = C/M per update period."""

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form; K[t] may hold up to M nodes."""
        state = self._state(setting, 0.0, 0, 0)
        return Kernels(random_kernel, no_observe, state, setting.scenario.n_nodes,
                       block=draw_block, run=run_random)  # fmt: skip


#: Largest step η: the thresholds θ_k ≤ 1 + η × update periods stay finite.
ETA_MAX = 1e6


class AoII(_Distributed):
    """Age of Incorrect Information pushes, rate-limited to δ = C/M (see the module doc).

    Parameters
    ----------
    overflow : {"accept", "cap"}
    eta : float
        η, the step of the quantile level λ_k per push above or below the budget (default
        0.2: over default-length runs at C = 2, 5, 10 the mean load stayed within 0 to
        −3.4% of C, where 0.05 gave −1.4% to +2.3%).
    """

    def __init__(self, overflow: str = "accept", eta: float = 0.2) -> None:
        super().__init__(overflow)
        self.eta = eta

    def validate(self) -> None:
        super().validate()
        e = self.eta
        if isinstance(e, bool) or not isinstance(e, int | float) or not 0 < e <= ETA_MAX:
            raise ConfigError(
                f"option 'eta' of policy 'aoii' must be a number in (0, {ETA_MAX:g}], got {e!r}"
            )

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form; K[t] may hold up to M nodes."""
        state = self._state(setting, float(self.eta), setting.n_node_tracks, HIST_BINS)
        return Kernels(aoii_kernel, no_observe, state, setting.scenario.n_nodes,
                       block=draw_block, run=run_aoii)  # fmt: skip
