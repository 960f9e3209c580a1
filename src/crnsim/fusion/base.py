"""What a fusion rule is: it turns the reports of each track into one estimate.

Rules work on grouped rows: report row r belongs to output track ``group[r]``. Covariances
are in the factored form of :mod:`crnsim.kalman` (columns p_pp, p_pv, p_vv).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


class FusionRule(Protocol):
    """Fuse grouped reports into one state and covariance per group."""

    name: str

    def __call__(
        self, group: IntArray, n_groups: int, pos: FloatArray, vel: FloatArray, cov: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Fuse reports.

        Parameters
        ----------
        group : (R,) int
            Output track of each report row, in ``[0, n_groups)``; every group is non-empty.
        n_groups
            Number of fused tracks.
        pos, vel : (R, 2)
            Reported position and velocity.
        cov : (R, 3)
            Reported factored covariance.

        Returns
        -------
        pos, vel : (n_groups, 2)
        cov : (n_groups, 3)
        """
        ...


def group_sum(group: IntArray, n_groups: int, values: FloatArray) -> FloatArray:
    """Sum the rows of ``values`` ((R,) or (R, d)) by group: (n_groups,) or (n_groups, d)."""
    out = np.zeros((n_groups, *values.shape[1:]))
    np.add.at(out, group, values)
    return out


def weighted_information_fusion(
    group: IntArray,
    n_groups: int,
    pos: FloatArray,
    vel: FloatArray,
    cov: FloatArray,
    weight: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Fuse by summed weighted information: P⁻¹ = Σ ωᵢ Pᵢ⁻¹, x = P Σ ωᵢ Pᵢ⁻¹ xᵢ.

    ``weight`` is (R,). With factored covariances the 4×4 inverse is a 2×2 one per axis pair.
    """
    a, b, c = cov[:, 0], cov[:, 1], cov[:, 2]
    w_det = weight / (a * c - b * b)
    y_pp, y_pv, y_vv = c * w_det, -b * w_det, a * w_det  # ω · B⁻¹
    info_pos = y_pp[:, None] * pos + y_pv[:, None] * vel
    info_vel = y_pv[:, None] * pos + y_vv[:, None] * vel
    stacked = np.column_stack((y_pp, y_pv, y_vv, info_pos, info_vel))
    s = group_sum(group, n_groups, stacked)
    s_pp, s_pv, s_vv = s[:, 0], s[:, 1], s[:, 2]
    det = s_pp * s_vv - s_pv * s_pv
    f_pp, f_pv, f_vv = s_vv / det, -s_pv / det, s_pp / det
    ip, iv = s[:, 3:5], s[:, 5:7]
    fused_pos = f_pp[:, None] * ip + f_pv[:, None] * iv
    fused_vel = f_pv[:, None] * ip + f_vv[:, None] * iv
    return fused_pos, fused_vel, np.column_stack((f_pp, f_pv, f_vv))
