import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crnsim import kalman
from crnsim.scenario import Scenario
from tests.reference import textbook_filter


def test_one_step_by_hand():
    # σ = 1, v_max = 5, dt = 1, q = 0.05. Start at z0 = (0, 0) with P = diag(1, 1, 25, 25).
    # Predict: p_pp = 1 + 25 + q/4 = 26.0125, p_pv = 25 + q/2 = 25.025, p_vv = 25 + q = 25.05.
    # Update with z1 = (3, 4): S = 27.0125, k_pos = 26.0125/27.0125, k_vel = 25.025/27.0125.
    state = np.zeros((1, 4))
    cov = np.array([[1.0, 0.0, 25.0]])
    kalman.predict(state, cov, 1.0, 0.05)
    np.testing.assert_allclose(cov, [[26.0125, 25.025, 25.05]])
    innov = kalman.update_stacked(state, cov, np.array([[3.0, 4.0]]), np.array([1.0]))
    assert innov[0] == 5.0
    k_pos, k_vel = 26.0125 / 27.0125, 25.025 / 27.0125
    np.testing.assert_allclose(state[0], [3 * k_pos, 4 * k_pos, 3 * k_vel, 4 * k_vel])
    np.testing.assert_allclose(
        cov[0], [26.0125 / 27.0125, 25.025 / 27.0125, 25.05 - 25.025**2 / 27.0125]
    )


@settings(max_examples=25, deadline=None)
@given(
    variance=st.floats(0.05, 50.0),
    q=st.floats(0.0, 1.0),
    dt=st.floats(0.2, 3.0),
    n_meas=st.integers(1, 30),
    n_coast=st.integers(0, 5),
    seed=st.integers(0, 2**16),
)
def test_factored_filter_equals_textbook(variance, q, dt, n_meas, n_coast, seed):
    sc = Scenario(process_noise=q, dt=dt)
    rng = np.random.default_rng(seed)
    zs = np.cumsum(rng.normal(0, 3, (n_meas, 2)), axis=0)
    states, covs, innov = textbook_filter(zs, variance, n_coast, sc)
    state = np.array([[zs[0, 0], zs[0, 1], 0.0, 0.0]])
    cov = np.array([[variance, 0.0, sc.speed_max**2]])
    for k in range(1, n_meas + n_coast):
        kalman.predict(state, cov, dt, q)
        if k < n_meas:
            got = kalman.update_stacked(state, cov, zs[k][None], np.array([variance]))
            np.testing.assert_allclose(got[0], innov[k], rtol=1e-9)
        np.testing.assert_allclose(state[0], states[k], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(kalman.covariance_matrix(cov)[0], covs[k], rtol=1e-9, atol=1e-9)


def test_multi_step_predict_equals_repeated():
    state = np.array([[1.0, 2.0, 0.5, -1.0]])
    cov = np.array([[2.0, 0.3, 0.7]])
    s2, c2 = state.copy(), cov.copy()
    kalman.predict(state, cov, 0.5, 0.1, steps=4)
    for _ in range(4):
        kalman.predict(s2, c2, 0.5, 0.1)
    np.testing.assert_allclose(state, s2)
    np.testing.assert_allclose(cov, c2)


def test_covariance_matrix_layout():
    full = kalman.covariance_matrix(np.array([[1.0, 2.0, 3.0]]))[0]
    np.testing.assert_array_equal(full, [[1, 0, 2, 0], [0, 1, 0, 2], [2, 0, 3, 0], [0, 2, 0, 3]])


@settings(max_examples=25, deadline=None)
@given(
    scale=st.sampled_from([1e-12, 1e-10, 1e-6, 1.0, 1e4]),
    shape=st.sampled_from([0.5, 2.0, 50.0]),
    q=st.sampled_from([0.0, 1e-9, 0.05, 10.0]),
    dt=st.sampled_from([0.01, 1.0, 20.0]),
    seed=st.integers(0, 2**16),
)
def test_covariances_stay_definite_at_the_extremes(scale, shape, q, dt, seed):
    from crnsim.fusion import make_rule
    from crnsim.scenario import Scenario
    from crnsim.simulation import simulate_network, streams

    sc = Scenario(n_cpi=300, variance_scale=scale, variance_shape=shape, process_noise=q, dt=dt,
                  speed_min=0.0, speed_max=1.0)  # fmt: skip
    _, h = simulate_network(sc, streams(seed))
    pp, pv, vv = h.snap_cov[:, 0], h.snap_cov[:, 1], h.snap_cov[:, 2]
    assert np.all(pp > 0) and np.all(vv > 0)
    assert np.all(pp * vv - pv * pv > 0)
    if h.snap_cov.shape[0]:  # information fusion of all of them stays finite
        group = np.zeros(h.snap_cov.shape[0], dtype=np.intp)
        p, _v, c = make_rule("information")(group, 1, h.snap_pos, h.snap_vel, h.snap_cov)
        assert np.all(np.isfinite(p)) and np.all(np.isfinite(c))
