"""Full feedback baseline: every node reports in every update period (C = M)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crnsim.policies.base import IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View


class Full:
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
        if view.capacity >= view.n_nodes:
            return np.arange(view.n_nodes, dtype=np.intp)
        unavailable = ~np.asarray(view.available, dtype=bool)
        return np.argsort(unavailable, kind="stable")[: view.capacity].astype(np.intp)
