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
  U ~ U[0, 1); after each period θ_k ← max(1, θ_k + η (x_k − δ)), x_k = 1 if it pushed.
  θ_k starts at 1, η = 0.05.

Overflow (``overflow``): ``accept`` (default) — the FC takes every push, the load varies
around C; ``cap`` — the FC keeps C pushes chosen uniformly at random, the others count as
not sent. Both run only as compiled kernels: a node's decision uses node-side information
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
def random_into(u: FloatArray, delta: float, out: IntArray) -> int:  # pragma: no cover
    """Nodes whose uniform is below δ into ``out``, ascending; returns how many."""
    n = 0
    for k in range(u.shape[0]):
        if u[k] < delta:
            out[n] = k
            n += 1
    return n


@njit
def aoii_into(
    fc: Any,
    sn: Any,
    p: int,
    wrong_for: FloatArray,
    theta: FloatArray,
    u: FloatArray,
    threshold: float,
    out: IntArray,
) -> int:  # pragma: no cover - compiled
    """The nodes that push this period into ``out``, ascending; returns how many.

    ``wrong_for`` (P,) is s_kj per node track, updated in place; period ``p``'s snapshot
    rows of ``sn`` (``crnsim.engine.loop.Snapshots``) are the tracks the nodes hold now;
    ``fc`` holds the broadcast estimates.
    """
    lo, hi = sn.offsets[p], sn.offsets[p + 1]
    snap_track, snap_state, node_of, target_of = sn.track, sn.state, sn.node_of, sn.target_of
    m = theta.shape[0]
    worst = np.zeros(m)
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
    n = 0
    for k in range(m):
        if worst[k] >= 1.0 and worst[k] + u[k] >= theta[k]:
            out[n] = k
            n += 1
    return n


@njit
def cap_into(out: IntArray, n: int, capacity: int, u: FloatArray) -> int:  # pragma: no cover
    """Keep ``capacity`` of the ``n`` pushes, those with the smallest uniforms (uniformly at
    random), ascending; returns how many are kept."""
    if n <= capacity:
        return n
    key = np.empty(n)
    for c in range(n):
        key[c] = u[out[c]]
    keep = np.sort(out[:n][np.argsort(key, kind="mergesort")[:capacity]])
    for c in range(capacity):
        out[c] = keep[c]
    return capacity


@njit
def adapt(
    theta: FloatArray, pushed: IntArray, delta: float, eta: float
) -> None:  # pragma: no cover
    """θ_k ← max(1, θ_k + η (x_k − δ)) for every node."""
    x = np.zeros(theta.shape[0])
    for c in range(pushed.shape[0]):
        x[pushed[c]] = 1.0
    for k in range(theta.shape[0]):
        theta[k] = max(1.0, theta[k] + eta * (x[k] - delta))


#: The compiled state: (δ, η, 1.0 if cap, C, d_I) (5,); AoII's θ_k (M,) and s_kj per node
#: track (P,); the block's uniforms (periods, 2M): per node whether to push, then its
#: place under a cap.
State = namedtuple("State", "constants theta wrong_for uniforms")
DELTA, ETA, CAP, CAPACITY, THRESHOLD = range(5)


@njit
def _capped(st: Any, p: int, n: int, out: IntArray) -> int:
    if st.constants[CAP] != 0.0:
        m = st.theta.shape[0]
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
    m = available.shape[0]
    n = aoii_into(fc, sn, p, st.wrong_for, st.theta, st.uniforms[p, :m],
                  st.constants[THRESHOLD], out)  # fmt: skip
    return _capped(st, p, n, out)


@njit
def adapt_kernel(st: Any, selected: IntArray, reports: Any) -> None:
    adapt(st.theta, selected, st.constants[DELTA], st.constants[ETA])


@njit
def run_random(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
               status: Any) -> int:  # fmt: skip
    return run_periods(random_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


@njit
def run_aoii(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
             status: Any) -> int:  # fmt: skip
    return run_periods(aoii_kernel, adapt_kernel, st, fc, prm, sn, rec, rep, first, p, status)


def draw_block(st: Any, rng: np.random.Generator, n_periods: int) -> Any:
    """The block's uniforms, (periods, 2M), from the policy stream."""
    return st._replace(uniforms=rng.random((n_periods, 2 * st.theta.shape[0])))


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

    def _state(self, setting: Setting, eta: float, n_tracks: int) -> Any:
        self.validate()
        sc = setting.scenario
        m = sc.n_nodes
        constants = np.array([sc.n_selected / m, eta, 1.0 if self.overflow == "cap" else 0.0,
                              sc.n_selected, sc.flag_threshold])  # fmt: skip
        return State(constants, np.ones(m), np.zeros(n_tracks), np.zeros((0, 2 * m)))


class DistRandom(_Distributed):
    """Each node pushes with probability δ = C/M per update period."""

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form; K[t] may hold up to M nodes."""
        state = self._state(setting, 0.0, 0)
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
        η, the step of the threshold θ_k (default 0.05).
    """

    def __init__(self, overflow: str = "accept", eta: float = 0.05) -> None:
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
        state = self._state(setting, float(self.eta), setting.n_node_tracks)
        return Kernels(aoii_kernel, adapt_kernel, state, setting.scenario.n_nodes,
                       block=draw_block, run=run_aoii)  # fmt: skip
