"""Policies with a bug of their user's, one per place crnsim calls user code (the tests
copy this module to a temporary PYTHONPATH as ``faulty``)."""

from __future__ import annotations

import os
import signal
import sys

import numpy as np

from crnsim.policies import KernelPolicy


class Fine:
    """The first C nodes, always."""

    def select(self, view, rng):
        return np.arange(view.capacity)


class SelectRaises(Fine):
    def select(self, view, rng):
        if view.t == 3:
            raise ValueError("no node fits\nsecond line")
        return super().select(view, rng)


class SelectExits(Fine):
    def __init__(self, code: int = 0) -> None:
        self.code = code

    def select(self, view, rng):
        sys.exit(self.code)


class SelectStops(Fine):
    def select(self, view, rng):
        raise StopIteration  # never taken for the end of the run


class SelectInterrupts(Fine):
    """Raises KeyboardInterrupt itself: no Ctrl-C, a bug."""

    def select(self, view, rng):
        raise KeyboardInterrupt


class SelectGetsCtrlC(Fine):
    """A real Ctrl-C arrives while it selects (the process signals itself)."""

    def select(self, view, rng):
        os.kill(os.getpid(), signal.SIGINT)
        return super().select(view, rng)


class ObserveRaises(Fine):
    def observe(self, reports):
        if reports.t == 2:
            raise ZeroDivisionError("division by zero")


class ResetRaises(Fine):
    def reset(self):
        raise RuntimeError("cannot reset")


class InitRaises(Fine):
    def __init__(self) -> None:
        raise TypeError("broken constructor")


class ValidateExits(Fine):
    def validate(self) -> None:
        raise SystemExit(3)


class TooFew(Fine):
    def select(self, view, rng):
        return np.arange(view.capacity - 1) if view.t == 4 else super().select(view, rng)


class KernelsRaise(KernelPolicy):
    """A compiled policy whose kernels(setting) fails."""

    def kernels(self, setting):
        raise KeyError("no such setting")


class BlockRaises(KernelPolicy):
    """Compiled kernels whose per-block Python step fails."""

    def kernels(self, setting):
        from tests.policies.user_policies import CompiledCycle

        def block(state, rng, n_periods):
            raise ValueError("no draws")

        return CompiledCycle().kernels(setting)._replace(block=block)
