"""Covariance intersection: consistent fusion when the reports' correlations are unknown."""

from __future__ import annotations

from crnsim.fusion.base import Fusion, FusionRule


class CovarianceIntersection(FusionRule):
    """P⁻¹ = Σ ωᵢ Pᵢ⁻¹ with Σ ωᵢ = 1, x = P Σ ωᵢ Pᵢ⁻¹ xᵢ.

    The weights are the fast, closed-form choice ωᵢ ∝ 1 / tr Pᵢ (Niehsen, 2002), which
    avoids an optimisation per track and, like any convex weighting, keeps the fused
    covariance consistent for any cross-correlation.
    """

    name = "covariance-intersection"
    code = Fusion.INTERSECTION
