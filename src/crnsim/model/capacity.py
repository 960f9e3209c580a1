"""The ``capacity`` family: how many reports the fusion center takes per update period.

``fixed``: C reports in every update period (C ≥ M is full feedback). ``rate``: each node
may report δ times per second, so the FC takes C_t = ⌊M δ Δt⌋ + Bernoulli(frac(M δ Δt))
reports in update period t (the authors' journal code). The family is closed in this
version: the period loop takes crnsim's kinds only.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import Field

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Capacity(Component):
    """Base of the ``capacity`` family."""

    family = "capacity"

    def peak(self, n_nodes: int, dt: float) -> int:
        """The most reports the FC takes in any period (the width of a selection)."""
        raise NotImplementedError

    def budget(self, n_nodes: int, dt: float) -> float:
        """The mean number of reports per period the FC may take: a policy's load budget."""
        raise NotImplementedError

    def per_period(
        self, rng: np.random.Generator, n_periods: int, n_nodes: int, dt: float
    ) -> npt.NDArray[np.intp] | None:
        """C_t of each update period, or None when it is :meth:`peak` in every one."""
        return None

    def possible(self, n_nodes: int, dt: float) -> list[int]:
        """Every C_t a period can have (ascending): what an exhaustive search must allow for."""
        return [min(self.peak(n_nodes, dt), n_nodes)]


class FixedCapacity(Capacity):
    """The paper's capacity: C nodes polled in every update period."""

    kind = "fixed"
    aliases: ClassVar[dict[str, str]] = {"c": "capacity"}

    c: int = Field(
        5,
        ge=1,
        le=10_000,
        description="C, nodes polled per update period; C >= M is full feedback.",
    )

    def peak(self, n_nodes: int, dt: float) -> int:
        return self.c

    def budget(self, n_nodes: int, dt: float) -> float:
        return float(min(self.c, n_nodes))


class RateCapacity(Capacity):
    """The journal's rate limit: every node may report δ times per second, so the FC takes
    C_t = ⌊M δ Δt⌋ + Bernoulli(frac(M δ Δt)) reports in update period t (at most M)."""

    kind = "rate"

    rate: float = Field(
        0.25,
        gt=0.0,
        le=1e6,
        description="delta, reports per node per second; the FC takes M delta dt per "
        "update period on average.",
    )

    def mean(self, n_nodes: int, dt: float) -> float:
        """M δ Δt, the expected C_t (before the cap at M)."""
        return n_nodes * self.rate * dt

    def peak(self, n_nodes: int, dt: float) -> int:
        # to 1e-9: M δ Δt = 7.000000000000001 (25 · 0.28 · 1) is 7, C_t is never 8
        return max(1, min(n_nodes, math.ceil(self.mean(n_nodes, dt) - 1e-9)))

    def budget(self, n_nodes: int, dt: float) -> float:
        return min(float(n_nodes), self.mean(n_nodes, dt))

    def possible(self, n_nodes: int, dt: float) -> list[int]:
        low = min(math.floor(self.mean(n_nodes, dt) + 1e-9), n_nodes)
        return sorted({low, self.peak(n_nodes, dt)})

    def per_period(
        self, rng: np.random.Generator, n_periods: int, n_nodes: int, dt: float
    ) -> npt.NDArray[np.intp]:
        x = self.mean(n_nodes, dt)
        whole = math.floor(x + 1e-9)  # to 1e-9, as the peak
        extra = rng.random(n_periods) < max(x - whole, 0.0)
        return np.minimum(whole + extra.astype(np.intp), n_nodes).astype(np.intp)


FAMILY = add_family(
    Family(
        "capacity",
        Capacity,
        "fixed",
        open=False,
        summary="how many reports the FC takes per period",
        waits_for="the period loop takes crnsim's kinds: a C_t of each update period",
    )
)
FAMILY.register(FixedCapacity)
FAMILY.register(RateCapacity)

__all__ = ["FAMILY", "Capacity", "FixedCapacity", "RateCapacity"]
