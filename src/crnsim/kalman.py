"""The constant-velocity Kalman filter on stacked tracks, in its exact factored form.

With F = [[I, dt·I], [0, I]], Q = q·G·Gᵀ (G = [dt²/2·I, dt·I]ᵀ), H = [I, 0], R = σ·I₂ and a
start covariance diag(σ, σ, v², v²), every covariance the filter ever holds has the form
``P = B ⊗ I₂`` with B = [[p_pp, p_pv], [p_pv, p_vv]]: the x and y axes are two identical
one-dimensional filters with one shared gain. So a track's covariance is three numbers
(p_pp, p_pv, p_vv), the gain is closed-form and no matrix is inverted. This is exact, not an
approximation; the tests check it against the textbook 4×4 filter.

States are rows ``[x, y, vx, vy]`` of an (n, 4) array; covariances rows of an (n, 3) array.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def transition(dt: float) -> FloatArray:
    """F, the 4×4 constant-velocity transition matrix."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    return f


def process_covariance(dt: float, q: float) -> FloatArray:
    """Q = q·G·Gᵀ with G = [[dt²/2·I], [dt·I]], 4×4."""
    g = np.vstack((dt * dt / 2.0 * np.eye(2), dt * np.eye(2)))
    return q * g @ g.T


def covariance_transition(dt: float, q: float) -> tuple[FloatArray, FloatArray]:
    """The prediction B ↦ F₂ B F₂ᵀ + Q₂ on factored rows: ``rows @ A + noise``.

    Returns A (3, 3) and noise (3,), for rows (p_pp, p_pv, p_vv).
    """
    a = np.array([[1.0, 0.0, 0.0], [2.0 * dt, 1.0, 0.0], [dt * dt, dt, 1.0]])
    noise = q * np.array([dt**4 / 4.0, dt**3 / 2.0, dt**2])
    return a, noise


def noise_terms(dt: float, q: float) -> tuple[float, float, float]:
    """(q·dt⁴/4, q·dt³/2, q·dt²): the factored Q, computed once for every path."""
    return q * dt**4 / 4.0, q * dt**3 / 2.0, q * dt**2


def predict(state: FloatArray, cov: FloatArray, dt: float, q: float, steps: int = 1) -> None:
    """Predict tracks ``steps`` CPIs ahead, in place.

    The arithmetic is elementwise and in a fixed order, the same as in the compiled
    kernel, so that both give bit-identical results.

    Parameters
    ----------
    state : (n, 4)
        States [x, y, vx, vy].
    cov : (n, 3)
        Factored covariances (p_pp, p_pv, p_vv).
    dt, q
        CPI duration and process-noise intensity q.
    steps
        Number of CPIs.
    """
    terms = noise_terms(dt, q)
    for _ in range(steps):
        predict_terms(state, cov, dt, *terms)


def predict_terms(
    state: FloatArray, cov: FloatArray, dt: float, qpp: float, qpv: float, qvv: float
) -> None:
    """One CPI of :func:`predict`, with the factored Q given as (q_pp, q_pv, q_vv)."""
    state[:, :2] += dt * state[:, 2:]
    pp, pv, vv = cov[:, 0], cov[:, 1], cov[:, 2]
    new_pp = pp + (2.0 * dt) * pv + (dt * dt) * vv + qpp
    new_pv = pv + dt * vv + qpv
    cov[:, 2] = vv + qvv
    cov[:, 1] = new_pv
    cov[:, 0] = new_pp


def update_stacked(
    state: FloatArray, cov: FloatArray, z: FloatArray, variance: FloatArray
) -> FloatArray:
    """Update predicted tracks with position measurements, in place; return the innovations.

    Parameters
    ----------
    state : (n, 4)
        Predicted states; replaced by the filtered ones.
    cov : (n, 3)
        Predicted factored covariances; replaced by the filtered ones.
    z : (n, 2)
        Measured positions.
    variance : (n,)
        σ, per-axis measurement variance (R = σ·I₂).

    Returns
    -------
    (n,) float
        Innovation magnitudes ‖z − H·x_pred‖.
    """
    resid = z - state[:, :2]
    pp, pv = cov[:, 0], cov[:, 1]
    s = pp + variance
    k_pos = pp / s  # the gain, the same on both axes
    k_vel = pv / s
    state[:, :2] += k_pos[:, None] * resid
    state[:, 2:] += k_vel[:, None] * resid
    cov[:, 2] -= k_vel * pv
    shrink = variance / s
    cov[:, 1] = pv * shrink
    cov[:, 0] = pp * shrink
    return np.sqrt(resid[:, 0] * resid[:, 0] + resid[:, 1] * resid[:, 1])


def covariance_matrix(cov: FloatArray) -> FloatArray:
    """Expand factored covariances (n, 3) to full 4×4 matrices (n, 4, 4), state [x, y, vx, vy]."""
    n = cov.shape[0]
    block = np.empty((n, 2, 2))
    block[:, 0, 0] = cov[:, 0]
    block[:, 0, 1] = block[:, 1, 0] = cov[:, 1]
    block[:, 1, 1] = cov[:, 2]
    return np.einsum("nab,ij->naibj", block, np.eye(2)).reshape(n, 4, 4)
