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

import math

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit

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


#: Relative margin by which a covariance is kept away from singular: p_vv ≥ (1 + ε) p_pv²/p_pp.
#: In exact arithmetic every covariance the filter holds is positive definite; in floating
#: point, extreme but valid scenarios (σ ≤ 1e-10 with q = 0) can round one onto or past
#: singular. The margin is far below any covariance a realistic scenario reaches, so it
#: changes nothing there (docs/model.md, "Numerics").
DEFINITE_MARGIN = 1e-9


@njit(inline=True)
def keep_definite(cov: FloatArray, t: int) -> None:
    """Raise p_vv of row ``t`` just enough that B = [[p_pp, p_pv], [p_pv, p_vv]] is definite."""
    pp = cov[t, 0]
    pv = cov[t, 1]
    floor = pv * pv / pp * (1.0 + DEFINITE_MARGIN)
    if cov[t, 2] <= floor:
        cov[t, 2] = floor if floor > 0.0 else 1e-300


@njit(inline=True)
def predict_row(
    state: FloatArray, cov: FloatArray, t: int, dt: float, qpp: float, qpv: float, qvv: float
) -> None:
    """Predict row ``t`` one CPI ahead, in place: x ← F x, B ← F₂ B F₂ᵀ + Q₂.

    ``(qpp, qpv, qvv)`` is the factored Q of :func:`noise_terms`. This and
    :func:`update_row` are the only implementation of the filter: the node stage, the fusion
    center's prediction and the stacked helpers below all call them.
    """
    state[t, 0] += dt * state[t, 2]
    state[t, 1] += dt * state[t, 3]
    pp = cov[t, 0]
    pv = cov[t, 1]
    vv = cov[t, 2]
    cov[t, 0] = pp + 2.0 * dt * pv + dt * dt * vv + qpp
    cov[t, 1] = pv + dt * vv + qpv
    cov[t, 2] = vv + qvv
    keep_definite(cov, t)


@njit(inline=True)
def update_row(
    state: FloatArray, cov: FloatArray, t: int, zx: float, zy: float, variance: float
) -> float:
    """Update predicted row ``t`` with the position measurement (zx, zy), R = σ·I₂, in place.

    Returns the innovation magnitude ‖z − H·x_pred‖.
    """
    rx = zx - state[t, 0]
    ry = zy - state[t, 1]
    pp = cov[t, 0]
    pv = cov[t, 1]
    s = pp + variance
    k_pos = pp / s  # the gain, the same on both axes
    k_vel = pv / s
    state[t, 0] += k_pos * rx
    state[t, 1] += k_pos * ry
    state[t, 2] += k_vel * rx
    state[t, 3] += k_vel * ry
    cov[t, 2] -= k_vel * pv
    shrink = variance / s
    cov[t, 1] = pv * shrink
    cov[t, 0] = pp * shrink
    keep_definite(cov, t)
    return math.sqrt(rx * rx + ry * ry)


@njit
def _predict_rows(
    state: FloatArray, cov: FloatArray, dt: float, qpp: float, qpv: float, qvv: float, steps: int
) -> None:
    for t in range(state.shape[0]):
        for _ in range(steps):
            predict_row(state, cov, t, dt, qpp, qpv, qvv)


@njit
def _update_rows(
    state: FloatArray, cov: FloatArray, z: FloatArray, variance: FloatArray, out: FloatArray
) -> None:
    for t in range(state.shape[0]):
        out[t] = update_row(state, cov, t, z[t, 0], z[t, 1], variance[t])


def predict(state: FloatArray, cov: FloatArray, dt: float, q: float, steps: int = 1) -> None:
    """Predict stacked tracks ``steps`` CPIs ahead, in place (calls :func:`predict_row`).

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
    _predict_rows(state, cov, float(dt), *noise_terms(dt, q), int(steps))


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
    out = np.empty(state.shape[0])
    _update_rows(
        state,
        cov,
        np.ascontiguousarray(z, dtype=np.float64),
        np.ascontiguousarray(variance, dtype=np.float64),
        out,
    )
    return out


def covariance_matrix(cov: FloatArray) -> FloatArray:
    """Expand factored covariances (n, 3) to full 4×4 matrices (n, 4, 4), state [x, y, vx, vy]."""
    n = cov.shape[0]
    block = np.empty((n, 2, 2))
    block[:, 0, 0] = cov[:, 0]
    block[:, 0, 1] = block[:, 1, 0] = cov[:, 1]
    block[:, 1, 1] = cov[:, 2]
    return np.einsum("nab,ij->naibj", block, np.eye(2)).reshape(n, 4, 4)
