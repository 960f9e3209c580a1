"""The paper's rule: the simple average of the reported states."""

from __future__ import annotations

import numpy as np

from crnsim.fusion.base import FloatArray, IntArray, group_sum


class MeanFusion:
    """Simple average of states (paper); the fused covariance is the average covariance."""

    name = "mean"

    def __call__(
        self, group: IntArray, n_groups: int, pos: FloatArray, vel: FloatArray, cov: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        count = np.bincount(group, minlength=n_groups).astype(np.float64)[:, None]
        s = group_sum(group, n_groups, np.column_stack((pos, vel, cov))) / count
        return s[:, 0:2], s[:, 2:4], s[:, 4:7]
