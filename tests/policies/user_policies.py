"""Policies as a user writes them in their own module (copied to a temporary PYTHONPATH by
the tests that run them in a subprocess or on workers)."""

from __future__ import annotations

from collections import namedtuple
from typing import ClassVar

import numba
import numpy as np

from crnsim.policies import BasePolicy, KernelPolicy
from crnsim.policies.compiled import Kernels, no_observe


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


# A compiled policy as a user writes it: numba kernels and a state, no crnsim internals.
# (The same code as docs/custom-policies.md's "A compiled policy".)
Cycle = namedtuple("Cycle", "next_node")


@numba.njit
def cycle_select(state, fc, prm, sn, p, t, available, out):
    m = available.shape[0]
    for c in range(out.shape[0]):
        out[c] = (state.next_node[0] + c) % m
    return out.shape[0]


@numba.njit
def cycle_observe(state, selected, reports):
    if selected.shape[0] > 0:
        state.next_node[0] = selected[selected.shape[0] - 1] + 1


class CompiledCycle(KernelPolicy):
    """Round-robin, compiled by the user: C nodes in cyclic order per update period."""

    def kernels(self, setting):
        state = Cycle(np.zeros(1, dtype=np.intp))
        return Kernels(cycle_select, cycle_observe, state, setting.scenario.n_selected)


#: The ways BrokenKernels breaks the protocol, by the code its state holds.
BROKEN = ("repeat", "beyond", "many", "few")


@numba.njit
def broken_select(state, fc, prm, sn, p, t, available, out):
    """One kernel for every kind of BROKEN (the engine's loop is compiled once per process
    and kernel: one kernel, one compilation), the kind's code in state[0]."""
    kind = state[0]
    if kind == 0:
        out[:] = 0  # the same node C times: the engine must refuse it
        return out.shape[0]
    if kind == 1:
        out[0] = available.shape[0]  # node M: out of range
        return out.shape[0]
    if kind == 2:
        return out.shape[0] + 1  # more than its width
    out[0] = 0
    return 1  # fewer than C: only pushes may vary in number


class BrokenKernels(KernelPolicy):
    """Compiled kernels that break the protocol, as ``kind`` says."""

    def __init__(self, kind: str = "repeat") -> None:
        self.kind = kind

    def kernels(self, setting):
        if self.kind == "untyped":  # a state without the field the kernel reads
            return Kernels(cycle_select, cycle_observe, np.zeros(1, dtype=np.intp),
                           setting.scenario.n_selected)  # fmt: skip
        state = np.array([BROKEN.index(self.kind)], dtype=np.intp)
        return Kernels(broken_select, no_observe, state, setting.scenario.n_selected)


class TwoFaced(BasePolicy):
    """Kernels that cycle, a select(view, rng) that always takes the first C nodes."""

    def kernels(self, setting):
        return CompiledCycle().kernels(setting)

    def select(self, view, rng):
        return np.arange(view.capacity)


class Leaky(KernelPolicy):
    """Keeps one state on the object: a second run starts where the first ended."""

    def kernels(self, setting):
        if not hasattr(self, "st"):
            self.st = Cycle(np.zeros(1, dtype=np.intp))
        return Kernels(cycle_select, cycle_observe, self.st, setting.scenario.n_selected)


class Peeks(KernelPolicy):
    """Records the setting it was given (to check who gets the truth)."""

    seen: ClassVar[list] = []

    def kernels(self, setting):
        Peeks.seen.append(setting.truth)
        return CompiledCycle().kernels(setting)
