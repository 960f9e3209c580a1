"""Information-weighted (inverse-covariance) fusion of independent estimates."""

from __future__ import annotations

import numpy as np

from crnsim.fusion.base import FloatArray, IntArray, weighted_information_fusion


class InformationFusion:
    """P = (Σ Pᵢ⁻¹)⁻¹, x = P Σ Pᵢ⁻¹ xᵢ: optimal if the reports' errors are independent."""

    name = "information"

    def __call__(
        self, group: IntArray, n_groups: int, pos: FloatArray, vel: FloatArray, cov: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        return weighted_information_fusion(group, n_groups, pos, vel, cov, np.ones(group.shape[0]))
