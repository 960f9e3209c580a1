"""Random selection (the paper's baseline): C distinct nodes uniformly at random."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crnsim.policies.base import IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View


class Random:
    """Select ``view.capacity`` distinct nodes uniformly at random, from the policy's rng."""

    def __repr__(self) -> str:
        return "Random()"

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Draw the nodes with ``rng.choice(M, C, replace=False)``, in the order drawn.

        Returns
        -------
        (view.capacity,) intp
        """
        return rng.choice(view.n_nodes, view.capacity, replace=False).astype(np.intp)
