"""Round-robin baseline: nodes in cyclic order 0, 1, …, M − 1, 0, …, C per update period."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crnsim.policies.base import IntArray

if TYPE_CHECKING:
    from crnsim.policies.base import Reports, View


class RoundRobin:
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
        start = getattr(self, "next_", 0) % view.n_nodes
        return ((start + np.arange(view.capacity)) % view.n_nodes).astype(np.intp)

    def observe(self, reports: Reports) -> None:
        """Advance the cycle past the last node selected in this update period."""
        if reports.selected.size:
            self.next_ = int(reports.selected[-1]) + 1
