"""Information fusion: the reports as independent estimates, weighted by their precision."""

from __future__ import annotations

from crnsim.fusion.base import Fusion, FusionRule


class InformationFusion(FusionRule):
    """P⁻¹ = Σ Pᵢ⁻¹, x = P Σ Pᵢ⁻¹ xᵢ (inverse-covariance weighting)."""

    name = "information"
    code = Fusion.INFORMATION
