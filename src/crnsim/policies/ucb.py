"""UCB1 node selection (the paper's learning baseline): arms are nodes.

The index of node k in update period t is ``μ_k + c √(2 ln t / n_k)``, where ``n_k`` is how
often node k was played and ``μ_k`` its mean reward; a node never played has index +∞. The
policy plays the C available nodes with the highest index; when fewer than C are available
it takes them all and fills with the highest-index others. Ties go to the lowest index.

Reward of a selected node (``reward="sum"``, default): ``Σ 1/σ_kj`` over the tracks it
reported, divided by the number of FC tracks after the update (0 when there are none).
``reward="mean"``: the mean of ``1/σ_kj`` over the tracks it reported (0 if none).
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING

import numpy as np

from crnsim.errors import ConfigError
from crnsim.policies.base import FloatArray, IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import Reports, View

#: Accepted values of :attr:`UCB.reward`.
REWARDS = ("sum", "mean")


def check_ucb_options(c: object, reward: object) -> None:
    """Raise :class:`ConfigError` naming the bad value if ``c`` or ``reward`` is invalid."""
    if reward not in REWARDS:
        raise ConfigError(f"unknown UCB reward {reward!r} (choose from {', '.join(REWARDS)})")
    if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(c) or c < 0:
        raise ConfigError(f"UCB exploration constant c must be a finite number >= 0, got {c!r}")


class UCB:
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
    """

    counts_: IntArray
    mean_reward_: FloatArray

    def __init__(self, c: float = 1.0, reward: str = "sum") -> None:
        self.c = c
        self.reward = reward

    def __repr__(self) -> str:
        return f"UCB(c={self.c!r}, reward={self.reward!r})"

    def reset(self) -> None:
        """Forget everything learned; the arrays are sized at the next :meth:`select`."""
        check_ucb_options(self.c, self.reward)
        self.counts_ = np.zeros(0, dtype=np.intp)
        self.mean_reward_ = np.zeros(0)

    def index(self, t: int) -> FloatArray:
        """The UCB1 index of every node in update period ``t``: (M,) float, +inf if untried."""
        n = self.counts_
        log_t = math.log(max(int(t), 1))
        bonus = self.c * np.sqrt(2.0 * log_t / np.maximum(n, 1))
        return np.where(n > 0, self.mean_reward_ + bonus, np.inf)

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Play the available nodes with the highest index; ``rng`` is unused.

        A view with a different number of nodes than the learned state (or no state yet,
        because :meth:`reset` was never called) starts learning afresh.

        Returns
        -------
        (view.capacity,) intp
            Available nodes first, each group by index descending, then lowest node index.
        """
        if getattr(self, "counts_", None) is None or self.counts_.size != view.n_nodes:
            self.reset()
            self.counts_ = np.zeros(view.n_nodes, dtype=np.intp)
            self.mean_reward_ = np.zeros(view.n_nodes)
        unavailable = ~np.asarray(view.available, dtype=bool)
        # lexsort: last key is primary; stable, so equal keys keep ascending node order
        order = np.lexsort((-self.index(view.t), unavailable))
        return order[: view.capacity].astype(np.intp)

    def observe(self, reports: Reports) -> None:
        """Score each selected node's report and update ``counts_`` and ``mean_reward_``.

        A selected node with no report rows gets reward 0.
        """
        if getattr(self, "counts_", None) is None or self.counts_.size == 0:
            raise RuntimeError("UCB.observe called before UCB.select")
        n_nodes = self.counts_.size
        selected = np.asarray(reports.selected, dtype=np.intp)
        node = np.asarray(reports.node, dtype=np.intp)
        inverse = 1.0 / np.asarray(reports.variance, dtype=np.float64)
        size = max(n_nodes, int(node.max()) + 1 if node.size else 0)
        total = np.bincount(node, weights=inverse, minlength=size)[selected]
        if self.reward == "sum":
            reward = total / reports.n_tracks if reports.n_tracks > 0 else np.zeros(selected.size)
        else:
            rows = np.bincount(node, minlength=size)[selected]
            reward = np.divide(total, rows, out=np.zeros(selected.size), where=rows > 0)
        self.counts_[selected] += 1
        self.mean_reward_[selected] += (reward - self.mean_reward_[selected]) / self.counts_[
            selected
        ]
