"""Covariance intersection: consistent fusion when the reports' correlations are unknown."""

from __future__ import annotations

import numpy as np

from crnsim.fusion.base import FloatArray, IntArray, weighted_information_fusion


class CovarianceIntersection:
    """P⁻¹ = Σ ωᵢ Pᵢ⁻¹ with Σ ωᵢ = 1, x = P Σ ωᵢ Pᵢ⁻¹ xᵢ.

    The weights are the fast, closed-form choice ωᵢ ∝ 1 / tr Pᵢ (Niehsen, 2002), which
    avoids an optimisation per track and, like any convex weighting, keeps the fused
    covariance consistent for any cross-correlation.
    """

    name = "covariance-intersection"

    def __call__(
        self, group: IntArray, n_groups: int, pos: FloatArray, vel: FloatArray, cov: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        inv_trace = 1.0 / (cov[:, 0] + cov[:, 2])  # tr(B ⊗ I₂) = 2 tr B; the 2 cancels
        weight = inv_trace / np.bincount(group, weights=inv_trace, minlength=n_groups)[group]
        return weighted_information_fusion(group, n_groups, pos, vel, cov, weight)
