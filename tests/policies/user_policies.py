"""Policies as a user writes them in their own module (copied to a temporary PYTHONPATH by
the tests that run them in a subprocess or on workers)."""

from __future__ import annotations

import numpy as np

from crnsim.policies import BasePolicy


class FirstAvailable(BasePolicy):
    """The first C available nodes, then the first unavailable ones; ``skip`` rotates them."""

    def __init__(self, skip: int = 0) -> None:
        self.skip = skip

    def select(self, view, rng):
        order = np.argsort(~np.asarray(view.available, dtype=bool), kind="stable")
        return np.roll(order, -self.skip)[: view.capacity]


class LeastPolled(BasePolicy):
    """Learns: the C nodes polled least often so far (ties: lowest index)."""

    def reset(self) -> None:
        self.counts_ = np.zeros(0, dtype=np.intp)

    def select(self, view, rng):
        if getattr(self, "counts_", np.zeros(0)).size != view.n_nodes:
            self.counts_ = np.zeros(view.n_nodes, dtype=np.intp)
        return np.argsort(self.counts_, kind="stable")[: view.capacity]

    def observe(self, reports) -> None:
        self.counts_[reports.selected] += 1


class LeastPolledNoReset:
    """The same, duck-typed, without reset(): its state must not leak from run to run."""

    def select(self, view, rng):
        if getattr(self, "counts_", np.zeros(0)).size != view.n_nodes:
            self.counts_ = np.zeros(view.n_nodes, dtype=np.intp)
        return np.argsort(self.counts_, kind="stable")[: view.capacity]

    def observe(self, reports) -> None:
        self.counts_[reports.selected] += 1


#: A policy object, named by an import path.
FIRST = FirstAvailable(skip=1)
