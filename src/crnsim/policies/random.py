"""Random selection (the paper's baseline): C distinct nodes uniformly at random."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crnsim.engine.jit import njit
from crnsim.policies.base import BasePolicy, FloatArray, IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import View


@njit
def select_into(uniforms: FloatArray, out: IntArray) -> None:  # pragma: no cover - compiled
    """The ``out.size`` nodes with the smallest of M independent uniforms, smallest first:
    a uniformly random subset, in uniformly random order."""
    order = np.argsort(uniforms, kind="mergesort")
    for c in range(out.shape[0]):
        out[c] = order[c]


class Random(BasePolicy):
    """Select ``view.capacity`` distinct nodes uniformly at random, from the policy's rng.

    Each selection draws M uniforms, ``rng.random(M)``, and takes the nodes of the C
    smallest (:func:`select_into`). The compiled engine draws the same uniforms from the
    same stream, a block of periods at a time, so both paths select the same nodes.
    """

    def __repr__(self) -> str:
        return "Random()"

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Draw the nodes.

        Returns
        -------
        (view.capacity,) intp
        """
        out = np.empty(view.capacity, dtype=np.intp)
        select_into(rng.random(view.n_nodes), out)
        return out
