"""What a fusion rule is: it turns the reports of each track into one estimate.

Rules work on grouped rows: report row r belongs to output track ``group[r]``. Covariances
are in the factored form of :mod:`crnsim.kalman` (columns p_pp, p_pv, p_vv). Every rule is
one branch of the compiled :func:`fuse_groups`, which the fusion center calls and which the
rule objects wrap: there is no second implementation.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Protocol

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


class Fusion(IntEnum):
    """The fusion rules, as the codes the compiled kernels take."""

    MEAN = 0
    INFORMATION = 1
    INTERSECTION = 2
    CLOSEST = 3


@njit
def fuse_groups(
    code: int,
    group: IntArray,
    n_groups: int,
    state: FloatArray,
    cov: FloatArray,
    out_state: FloatArray,
    out_cov: FloatArray,
    rank: FloatArray,
) -> None:
    """Fuse report rows by group into ``out_state`` (G, 4) and ``out_cov`` (G, 3), in place.

    ``CLOSEST``: the row of the smallest ``rank`` (R,) of each group, the first of equals
    (the FC ranks a report by the distance from its node to the position it reports);
    ``rank`` is read by no other rule.
    ``MEAN``: the simple average of states and of covariances (the paper).
    ``INFORMATION``: P⁻¹ = Σ Pᵢ⁻¹, x = P Σ Pᵢ⁻¹ xᵢ. ``INTERSECTION``: the same with weights
    ωᵢ ∝ 1/tr Pᵢ, Σ ωᵢ = 1 per group. With factored covariances each 4×4 inverse is a 2×2
    one. Sums run in row order.
    """
    if code == Fusion.CLOSEST:
        best = np.full(n_groups, -1, dtype=np.intp)
        for r in range(group.shape[0]):
            g = group[r]
            if best[g] < 0 or rank[r] < rank[best[g]]:
                best[g] = r
        for g in range(n_groups):
            for i in range(4):
                out_state[g, i] = state[best[g], i]
            for i in range(3):
                out_cov[g, i] = cov[best[g], i]
        return
    acc = np.zeros((n_groups, 7))
    count = np.zeros(n_groups)
    inv_trace = np.zeros(n_groups)
    for r in range(group.shape[0]):
        g = group[r]
        count[g] += 1.0
        if code == Fusion.INTERSECTION:
            inv_trace[g] += 1.0 / (cov[r, 0] + cov[r, 2])  # tr(B ⊗ I₂) = 2 tr B; 2 cancels
    for r in range(group.shape[0]):
        g = group[r]
        px, py, vx, vy = state[r, 0], state[r, 1], state[r, 2], state[r, 3]
        a, b, c = cov[r, 0], cov[r, 1], cov[r, 2]
        if code == Fusion.MEAN:
            acc[g, 0] += px
            acc[g, 1] += py
            acc[g, 2] += vx
            acc[g, 3] += vy
            acc[g, 4] += a
            acc[g, 5] += b
            acc[g, 6] += c
            continue
        w = 1.0 if code == Fusion.INFORMATION else (1.0 / (a + c)) / inv_trace[g]
        w_det = w / (a * c - b * b)
        y_pp, y_pv, y_vv = c * w_det, -b * w_det, a * w_det  # ω · B⁻¹
        acc[g, 0] += y_pp
        acc[g, 1] += y_pv
        acc[g, 2] += y_vv
        acc[g, 3] += y_pp * px + y_pv * vx
        acc[g, 4] += y_pp * py + y_pv * vy
        acc[g, 5] += y_pv * px + y_vv * vx
        acc[g, 6] += y_pv * py + y_vv * vy
    for g in range(n_groups):
        if code == Fusion.MEAN:
            n = count[g]
            for i in range(4):
                out_state[g, i] = acc[g, i] / n
            for i in range(3):
                out_cov[g, i] = acc[g, 4 + i] / n
            continue
        s_pp, s_pv, s_vv = acc[g, 0], acc[g, 1], acc[g, 2]
        det = s_pp * s_vv - s_pv * s_pv
        f_pp, f_pv, f_vv = s_vv / det, -s_pv / det, s_pp / det
        out_state[g, 0] = f_pp * acc[g, 3] + f_pv * acc[g, 5]
        out_state[g, 1] = f_pp * acc[g, 4] + f_pv * acc[g, 6]
        out_state[g, 2] = f_pv * acc[g, 3] + f_vv * acc[g, 5]
        out_state[g, 3] = f_pv * acc[g, 4] + f_vv * acc[g, 6]
        out_cov[g, 0] = f_pp
        out_cov[g, 1] = f_pv
        out_cov[g, 2] = f_vv


class FusionRule:
    """Fuse grouped reports into one state and covariance per group (wraps :func:`fuse_groups`)."""

    name: str = ""
    code: Fusion = Fusion.MEAN

    def __call__(
        self,
        group: IntArray,
        n_groups: int,
        pos: FloatArray,
        vel: FloatArray,
        cov: FloatArray,
        rank: FloatArray | None = None,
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
        rank : (R,), optional
            The rank of each row for ``closest`` (default: all equal, the first row wins).

        Returns
        -------
        pos, vel : (n_groups, 2)
        cov : (n_groups, 3)
        """
        state = np.ascontiguousarray(np.column_stack((pos, vel)), dtype=np.float64)
        out_state, out_cov = np.zeros((n_groups, 4)), np.zeros((n_groups, 3))
        fuse_groups(
            int(self.code),
            np.ascontiguousarray(group, dtype=np.intp),
            int(n_groups),
            state,
            np.ascontiguousarray(cov, dtype=np.float64),
            out_state,
            out_cov,
            np.zeros(len(group)) if rank is None else np.ascontiguousarray(rank, dtype=np.float64),
        )
        return out_state[:, :2], out_state[:, 2:], out_cov


class RuleFactory(Protocol):
    def __call__(self) -> FusionRule: ...
