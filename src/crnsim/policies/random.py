"""Random selection (the paper's baseline): C distinct nodes uniformly at random."""

from __future__ import annotations

from collections import namedtuple
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.policies.base import BasePolicy, FloatArray, IntArray
from crnsim.policies.compiled import Kernels, Setting, no_observe

if TYPE_CHECKING:
    from crnsim.policies.base import View


@njit
def select_into(uniforms: FloatArray, out: IntArray) -> None:
    """The ``out.size`` nodes with the smallest of M independent uniforms, smallest first:
    a uniformly random subset, in uniformly random order."""
    order = np.argsort(uniforms, kind="mergesort")
    for c in range(out.shape[0]):
        out[c] = order[c]


#: The compiled state: the block's uniforms, (periods, M), drawn a block at a time.
State = namedtuple("State", "uniforms")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    select_into(st.uniforms[p], out)
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


def draw_block(st: Any, rng: np.random.Generator, n_periods: int) -> Any:
    """The block's uniforms: the same draws, in the same order, as :meth:`Random.select`."""
    return State(rng.random((n_periods, st.uniforms.shape[1])))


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

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form: each block's uniforms drawn before it."""
        state = State(np.zeros((0, setting.scenario.n_nodes)))
        return Kernels(select_kernel, no_observe, state, setting.scenario.n_selected,
                       block=draw_block, run=run)  # fmt: skip
