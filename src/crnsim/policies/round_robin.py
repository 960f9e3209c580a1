"""Round-robin baseline: nodes in cyclic order 0, 1, …, M − 1, 0, …, C per update period."""

from __future__ import annotations

from collections import namedtuple
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.policies.base import BasePolicy, IntArray
from crnsim.policies.compiled import Kernels, Setting

if TYPE_CHECKING:
    from crnsim.policies.base import Reports, View


@njit
def select_into(start: int, n_nodes: int, out: IntArray) -> None:
    """The ``out.size`` nodes from ``start`` on, cyclically."""
    for c in range(out.shape[0]):
        out[c] = (start + c) % n_nodes


#: The compiled state: the node the next selection starts from, (1,).
State = namedtuple("State", "next_node")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    m = available.shape[0]
    select_into(st.next_node[0] % m, m, out)
    return out.shape[0]


@njit
def observe_kernel(st: Any, selected: IntArray, reports: Any) -> None:
    if selected.shape[0] > 0:
        st.next_node[0] = selected[selected.shape[0] - 1] + 1


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, observe_kernel, st, fc, prm, sn, rec, rep, first, p, status)


class RoundRobin(BasePolicy):
    """Poll the nodes in cyclic order, C per update period.

    ``select`` is a pure function of the state: it returns the C nodes that follow on from
    ``next_``. The cycle advances in :meth:`observe`, which the engine calls after every
    update period, so selecting twice from the same state gives the same answer.

    Attributes
    ----------
    next_ : int
        The node the next selection starts from; 0 after :meth:`reset`.
    """

    next_: int

    def __repr__(self) -> str:
        return "RoundRobin()"

    def reset(self) -> None:
        """Start the cycle again at node 0."""
        self.next_ = 0

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """The ``view.capacity`` nodes from ``next_`` on, cyclically; ``rng`` is unused.

        Returns
        -------
        (view.capacity,) intp
        """
        out = np.empty(view.capacity, dtype=np.intp)
        select_into(getattr(self, "next_", 0) % view.n_nodes, view.n_nodes, out)
        return out

    def observe(self, reports: Reports) -> None:
        """Advance the cycle past the last node selected in this update period."""
        if reports.selected.size:
            self.next_ = int(reports.selected[-1]) + 1

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form: the cycle's next node in the state, written back after."""
        state = State(np.array([getattr(self, "next_", 0)], dtype=np.intp))
        return Kernels(select_kernel, observe_kernel, state, setting.scenario.n_selected,
                       finish=self._learned, run=run)  # fmt: skip

    def _learned(self, st: Any) -> None:
        self.next_ = int(st.next_node[0])
