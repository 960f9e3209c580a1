"""Full feedback baseline: every node reports in every update period (C = M)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.policies.base import BasePolicy, BoolArray, IntArray
from crnsim.policies.compiled import Kernels, Setting, no_observe

if TYPE_CHECKING:
    from crnsim.policies.base import View


@njit
def select_into(available: BoolArray, out: IntArray) -> None:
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


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    select_into(available, out)
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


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

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form (no state)."""
        return Kernels(select_kernel, no_observe, (0,), setting.scenario.n_selected, run=run)
