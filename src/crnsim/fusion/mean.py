"""The paper's rule: the simple average of the reported states."""

from __future__ import annotations

from crnsim.fusion.base import Fusion, FusionRule


class MeanFusion(FusionRule):
    """Simple average of states (paper); the fused covariance is the average covariance."""

    name = "mean"
    code = Fusion.MEAN
