"""UCB1 node selection (the paper's learning baseline): arms are nodes.

The index of node k in update period t is ``μ_k + c √(2 ln t / n_k)``, where ``n_k`` is how
often node k was played and ``μ_k`` its mean reward; a node never played has index +∞. The
policy plays the C available nodes with the highest index; when fewer than C are available
it takes them all and fills with the highest-index others. Ties go to the lowest index.

Reward of a selected node (``reward="sum"``, default): ``Σ 1/σ_kj`` over the tracks it
reported, divided by the number of FC tracks after the update (0 when there are none).
``reward="mean"``: the mean of ``1/σ_kj`` over the tracks it reported (0 if none).

:func:`select_into` and :func:`observe_into` are the only implementation: :class:`UCB`'s
methods call them, and so does the compiled engine.
"""

from __future__ import annotations

import math
import numbers
from collections import namedtuple
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.errors import ConfigError
from crnsim.policies.base import BasePolicy, BoolArray, FloatArray, IntArray
from crnsim.policies.compiled import Kernels, Setting

if TYPE_CHECKING:
    from crnsim.policies.base import Reports, View

#: Accepted values of :attr:`UCB.reward`.
REWARDS = ("sum", "mean")


#: Largest exploration constant c: the index μ_k + c √(2 ln t / n_k) stays finite (rewards are
#: at most about 1e26 per track, ln t ≤ ln 1e7).
C_MAX = 1e6


def check_ucb_options(c: object, reward: object) -> None:
    """Raise :class:`ConfigError` naming the bad value if ``c`` or ``reward`` is invalid."""
    if reward not in REWARDS:
        raise ConfigError(f"unknown UCB reward {reward!r} (choose from {', '.join(REWARDS)})")
    if isinstance(c, bool) or not isinstance(c, numbers.Real) or not 0 <= float(c) <= C_MAX:
        raise ConfigError(
            f"option 'c' of policy 'ucb' (the exploration constant) must be a number in "
            f"[0, {C_MAX:g}], got {c!r}"
        )


@njit
def index_into(counts: IntArray, means: FloatArray, t: int, c: float, out: FloatArray) -> None:
    """The UCB1 index of every node in update period ``t`` into ``out`` (+inf if untried)."""
    log_t = math.log(max(t, 1))
    for k in range(counts.shape[0]):
        if counts[k] > 0:
            out[k] = means[k] + c * math.sqrt(2.0 * log_t / counts[k])
        else:
            out[k] = np.inf


@njit
def select_into(
    available: BoolArray, counts: IntArray, means: FloatArray, t: int, c: float, out: IntArray
) -> None:
    """``out.size`` nodes: available first, each group by index descending, then lowest node."""
    m = counts.shape[0]
    index = np.empty(m)
    index_into(counts, means, t, c, index)
    taken = np.zeros(m, dtype=np.bool_)
    for s in range(out.shape[0]):
        pick = -1
        for k in range(m):
            if taken[k]:
                continue
            if pick < 0:
                pick = k
                continue
            ua, ub = not available[k], not available[pick]
            if ua < ub or (ua == ub and index[k] > index[pick]):
                pick = k
        taken[pick] = True
        out[s] = pick


@njit
def observe_into(
    counts: IntArray,
    means: FloatArray,
    selected: IntArray,
    node: IntArray,
    variance: FloatArray,
    n_tracks: int,
    mean_reward: bool,
) -> None:
    """Score each selected node's report rows (node (R,), variance (R,)) and update the
    counts and running means in place. A selected node with no rows gets reward 0."""
    m = counts.shape[0]
    total = np.zeros(m)
    rows = np.zeros(m)
    for r in range(node.shape[0]):
        total[node[r]] += 1.0 / variance[r]
        rows[node[r]] += 1.0
    for s in range(selected.shape[0]):
        k = selected[s]
        if mean_reward:
            reward = total[k] / rows[k] if rows[k] > 0 else 0.0
        else:
            reward = total[k] / n_tracks if n_tracks > 0 else 0.0
        counts[k] += 1
        means[k] += (reward - means[k]) / counts[k]


#: The compiled state: n_k (M,), μ_k (M,), and (c, 1.0 if reward is "mean") (2,).
State = namedtuple("State", "counts means options")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    select_into(available, st.counts, st.means, t, st.options[0], out)
    return out.shape[0]


@njit
def observe_kernel(st: Any, selected: IntArray, rep: Any) -> None:
    n = rep.n[0]
    observe_into(st.counts, st.means, selected, rep.node[:n], rep.variance[:n], rep.n[1],
                 st.options[1] != 0.0)  # fmt: skip


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, observe_kernel, st, fc, prm, sn, rec, rep, first, p, status)


class UCB(BasePolicy):
    """UCB1 over nodes.

    Parameters
    ----------
    c : float
        c, the exploration constant (paper: 1).
    reward : {"sum", "mean"}
        How a selected node's report is scored; see the module doc.

    Attributes
    ----------
    counts_ : (M,) int
        n_k, times node k was played (reported on) since :meth:`reset`.
    mean_reward_ : (M,) float
        μ_k, the running mean of node k's rewards.

    Notes
    -----
    Its spec is ``ucb:c=2,reward=mean``.
    """

    counts_: IntArray
    mean_reward_: FloatArray

    def __init__(self, c: float = 1.0, reward: str = "sum") -> None:
        self.c = c
        self.reward = reward

    def __repr__(self) -> str:
        return f"UCB(c={self.c!r}, reward={self.reward!r})"

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming a bad ``c`` or ``reward``."""
        check_ucb_options(self.c, self.reward)

    def reset(self) -> None:
        """Forget everything learned; the arrays are sized at the next :meth:`select`."""
        self.validate()
        self.counts_ = np.zeros(0, dtype=np.intp)
        self.mean_reward_ = np.zeros(0)

    def _ensure(self, n_nodes: int) -> None:
        if getattr(self, "counts_", None) is None or self.counts_.size != n_nodes:
            self.reset()
            self.counts_ = np.zeros(n_nodes, dtype=np.intp)
            self.mean_reward_ = np.zeros(n_nodes)

    def index(self, t: int) -> FloatArray:
        """The UCB1 index of every node in update period ``t``: (M,) float, +inf if untried."""
        out = np.empty(self.counts_.size)
        index_into(self.counts_, self.mean_reward_, int(t), float(self.c), out)
        return out

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Play the available nodes with the highest index; ``rng`` is unused.

        A view with a different number of nodes than the learned state (or no state yet,
        because :meth:`reset` was never called) starts learning afresh.

        Returns
        -------
        (view.capacity,) intp
            Available nodes first, each group by index descending, then lowest node index.
        """
        self._ensure(view.n_nodes)
        out = np.empty(view.capacity, dtype=np.intp)
        available = np.ascontiguousarray(view.available, dtype=np.bool_)
        select_into(available, self.counts_, self.mean_reward_, int(view.t), float(self.c), out)
        return out

    def observe(self, reports: Reports) -> None:
        """Score each selected node's report and update ``counts_`` and ``mean_reward_``.

        A selected node with no report rows gets reward 0.
        """
        if getattr(self, "counts_", None) is None or self.counts_.size == 0:
            raise RuntimeError("UCB.observe called before UCB.select")
        observe_into(
            self.counts_,
            self.mean_reward_,
            np.ascontiguousarray(reports.selected, dtype=np.intp),
            np.ascontiguousarray(reports.node, dtype=np.intp),
            np.ascontiguousarray(reports.variance, dtype=np.float64),
            int(reports.n_tracks),
            self.reward == "mean",
        )

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form: fresh counts and means, written back to the object after."""
        self.validate()
        m = setting.scenario.n_nodes
        options = np.array([float(self.c), 1.0 if self.reward == "mean" else 0.0])
        state = State(np.zeros(m, dtype=np.intp), np.zeros(m), options)
        return Kernels(select_kernel, observe_kernel, state, setting.scenario.n_selected,
                       finish=self._learned, run=run)  # fmt: skip

    def _learned(self, st: Any) -> None:
        self.counts_, self.mean_reward_ = st.counts, st.means
