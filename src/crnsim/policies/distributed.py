"""Distributed updating (EXTENSIONS.md §4; Howard, Martone, Buehrer, arXiv 2307.12936).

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
not sent. Both run only in the compiled engine: a node's decision uses node-side
information (its own tracks, the FC's broadcast) that no View carries.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.policies.base import BasePolicy, FloatArray, IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View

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


class _Distributed(BasePolicy):
    """What the distributed policies share: the overflow rule, and no View-based select."""

    #: The FC does not select; nodes push (the engine reads this).
    distributed = True

    def __init__(self, overflow: str = "accept") -> None:
        self.overflow = overflow

    def validate(self) -> None:
        if self.overflow not in OVERFLOWS:
            raise ConfigError(
                f"unknown overflow {self.overflow!r} (choose from {', '.join(OVERFLOWS)})"
            )

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Refused: the nodes decide, from node-side information no View carries."""
        raise ConfigError(
            f"policy {self.name!r} is distributed (the nodes decide when to push) and runs only "
            "in crnsim's engine, not from a View"
        )


class DistRandom(_Distributed):
    """Each node pushes with probability δ = C/M per update period."""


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
        if isinstance(e, bool) or not isinstance(e, int | float) or not math.isfinite(e) or e <= 0:
            raise ConfigError(f"option 'eta' of policy 'aoii' must be a number > 0, got {e!r}")
