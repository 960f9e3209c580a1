"""A user's components, as a user's module would define them (for tests/test_components.py)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from crnsim.model.filter import Filter
from crnsim.model.layout import Layout
from crnsim.model.noise import Noise
from crnsim.model.sensing import PaperSensing, Sensing


class FirstNodes(Sensing):
    """The first round(fraction · M) nodes see every target; the others none. No draws."""

    kind = "first-nodes"
    fraction: float = Field(0.5, ge=0.0, le=1.0, description="Share of nodes that see all.")

    def visible(self, rng, position, n_nodes):
        k = round(self.fraction * n_nodes)
        out = np.zeros((position.shape[0], n_nodes), dtype=bool)
        out[:, :k] = True
        return out

    @property
    def share(self) -> float:
        return self.fraction


class Coin(Sensing):
    """Each pair sees with probability p, from the component's own stream."""

    kind = "coin"
    p: float = Field(0.3, ge=0.0, le=1.0)

    def visible(self, rng, position, n_nodes):
        return rng.random((position.shape[0], n_nodes)) < self.p


class RangeNoise(Noise):
    """σ grows with the distance of the target's first position from the origin."""

    kind = "range-noise"
    per_km: float = Field(1.0, gt=0.0, le=1e6)

    def variance(self, rng, position, n_nodes):
        d = np.hypot(position[:, 0], position[:, 1]) / 1000.0
        return np.repeat((0.1 + self.per_km * d)[:, None], n_nodes, axis=1)


class WrongShape(Sensing):
    kind = "wrong-shape"

    def visible(self, rng, position, n_nodes):
        return np.ones((position.shape[0], n_nodes + 1), dtype=bool)


class NotBool(Sensing):
    kind = "not-bool"

    def visible(self, rng, position, n_nodes):
        return np.ones((position.shape[0], n_nodes))


class Raises(Sensing):
    kind = "raises"

    def visible(self, rng, position, n_nodes):
        raise RuntimeError("my bug")


class NegativeNoise(Noise):
    kind = "negative"

    def variance(self, rng, position, n_nodes):
        return -np.ones((position.shape[0], n_nodes))


class MyFilter(Filter):
    """A filter of a closed family: refused."""

    kind = "mine"


class DrawsTwice(PaperSensing):
    """A user's subclass of the paper's sensing that draws twice as many numbers."""

    def visible(self, rng, position, n_nodes):
        rng.random((position.shape[0], n_nodes))
        return rng.random((position.shape[0], n_nodes)) < self.observe_prob


class InitBug(Sensing):
    """A component whose construction raises what a user's bug would."""

    x: float = 1.0

    def __init__(self, **options):
        raise RuntimeError("my init bug")


class PerMeasurement(Noise):
    """Claims a variance per measurement, which only crnsim's range kind can have."""

    kind = "per-measurement"
    per_measurement = True

    def variance(self, rng, position, n_nodes):
        return np.ones((position.shape[0], n_nodes))


class NoWhere(Layout):
    """Says it has positions and returns None."""

    kind = "nowhere"

    def positions(self, rng, n_nodes, region_size):
        return None
