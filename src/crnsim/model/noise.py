"""The ``noise`` family: the error of each node's measurements of a target.

``inverse-gamma``: each (node, target) pair measures with per-axis variance σ_kj ~
InverseGamma(a, b), drawn at the target's birth. ``range``: the standard deviation grows
with the distance d from the node, σ(d) = σ₀ d / r, measurement by measurement (it needs node
positions: a ``layout``). The family is open: a subclass of :class:`Noise` with a
``variance`` method (one variance per pair, drawn at birth) runs in the engine
(docs/components.md).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import Field

from crnsim.errors import ConfigError
from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family

FloatArray = npt.NDArray[np.float64]


class Noise(Component):
    """Base of the ``noise`` family: subclass it and define :meth:`variance`."""

    family = "noise"
    #: Whether the variance changes measurement by measurement (computed in the node stage's
    #: compiled kernel; crnsim's ``range`` kind only in this version) rather than once per
    #: (node, target) pair by :meth:`variance`.
    per_measurement: ClassVar[bool] = False

    def variance(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> FloatArray:
        """Per-axis measurement variance σ_kj (m²) of each (target, node) pair.

        Parameters are those of :meth:`crnsim.model.sensing.Sensing.visible`; returns an
        (N, M) array of finite, positive variances.
        """
        raise NotImplementedError(f"{type(self).__qualname__} defines no variance()")

    @property
    def typical_variance(self) -> float:
        """A typical σ_kj (m²): what a policy assumes of a pair it knows nothing of
        (info-gain's prior). A component that has no such value cannot serve info-gain."""
        raise ConfigError(
            f"noise kind {self.spec()!r} defines no typical_variance, which info-gain needs"
        )


class InverseGammaNoise(Noise):
    """The paper's noise: σ_kj ~ InverseGamma(a, b) per (node, target) pair."""

    kind = "inverse-gamma"
    stream = "scene"
    aliases: ClassVar[dict[str, str]] = {"shape": "variance_shape", "scale": "variance_scale"}

    shape: float = Field(
        2.0, ge=0.1, le=1e6, description="a, shape of the inverse-gamma measurement variance σ_kj."
    )
    scale: float = Field(
        1.0,
        ge=1e-12,
        le=1e12,
        description="b, scale of the inverse-gamma measurement variance σ_kj (m²).",
    )

    def variance(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> FloatArray:
        # InverseGamma(a, scale b) is b / Gamma(a, 1).
        out: FloatArray = self.scale / rng.gamma(self.shape, 1.0, (position.shape[0], n_nodes))
        return out

    @property
    def typical_variance(self) -> float:
        """The mean b / (a − 1) when a > 1; else (no mean) the mode b / (a + 1)."""
        a, b = self.shape, self.scale
        return b / (a - 1.0) if a > 1.0 else b / (a + 1.0)


class RangeNoise(Noise):
    """σ(d) = σ₀ d / r: noise that grows with the range d from the node (the journal's)."""

    kind = "range"
    per_measurement = True
    needs_positions = True

    sigma0: float = Field(
        0.01,
        gt=0.0,
        le=1e6,
        description="sigma_0, the per-axis standard deviation (m) at the reference range r.",
    )
    reference: float | None = Field(
        None,
        gt=0.0,
        le=1e9,
        description="r, the reference range (m); default: the disk sensing's radius.",
    )
    min_range: float = Field(
        1.0,
        gt=0.0,
        le=1e9,
        description="Ranges below it count as it (m), so that no measurement is exact.",
    )

    def variance(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> FloatArray:
        raise NotImplementedError("range noise is per measurement: the node stage computes it")

    def terms(self, reference: float) -> tuple[float, float]:
        """(σ₀² / r², d_min²): a measurement at range d has variance (σ₀²/r²)·max(d², d_min²)."""
        return self.sigma0**2 / reference**2, self.min_range**2

    @property
    def typical_variance(self) -> float:
        """σ₀²/2, the mean variance of a target uniform in a disk of radius r; the network's
        (which knows the disk and r) is :func:`crnsim.model.sections.typical_variance`."""
        return self.sigma0**2 / 2.0


FAMILY = add_family(
    Family("noise", Noise, "inverse-gamma", open=True, summary="each measurement's error")
)
FAMILY.register(InverseGammaNoise)
FAMILY.register(RangeNoise)

__all__ = ["FAMILY", "InverseGammaNoise", "Noise", "RangeNoise"]
