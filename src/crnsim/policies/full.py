"""Full feedback baseline: every node reports in every update period (C = M)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crnsim.engine.jit import njit
from crnsim.policies.base import BasePolicy, BoolArray, IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View


@njit
def select_into(available: BoolArray, out: IntArray) -> None:  # pragma: no cover - compiled
    """Every node in index order if ``out.size`` ≥ M; else the first ``out.size`` nodes,
    available ones first, each group by lowest index."""
    if out.shape[0] >= available.shape[0]:
        for k in range(available.shape[0]):
            out[k] = k
        return
    c = 0
    for want in (True, False):
        for k in range(available.shape[0]):
            if c < out.shape[0] and available[k] == want:
                out[c] = k
                c += 1


class Full(BasePolicy):
    """Select every node, 0, …, M − 1.

    The engine runs this policy with capacity M. Given a smaller capacity it still conforms:
    it returns the first ``view.capacity`` nodes with the available ones first, each group
    by lowest index.
    """

    def __repr__(self) -> str:
        return "Full()"

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """All nodes if ``view.capacity >= M``; ``rng`` is unused.

        Returns
        -------
        (view.capacity,) intp
        """
        out = np.empty(view.capacity, dtype=np.intp)
        select_into(np.ascontiguousarray(view.available, dtype=np.bool_), out)
        return out
