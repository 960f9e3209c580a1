import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crnsim import kalman
from crnsim.errors import ConfigError
from crnsim.fusion import RULES, make_rule
from tests.reference import fuse_literal


def test_mean_by_hand():
    pos = np.array([[0.0, 0.0], [2.0, 4.0], [10.0, 10.0]])
    vel = np.array([[1.0, 1.0], [3.0, 1.0], [0.0, 0.0]])
    cov = np.array([[1.0, 0.0, 2.0], [3.0, 1.0, 4.0], [5.0, 0.0, 5.0]])
    p, v, c = make_rule("mean")(np.array([0, 0, 1]), 2, pos, vel, cov)
    np.testing.assert_allclose(p, [[1.0, 2.0], [10.0, 10.0]])
    np.testing.assert_allclose(v, [[2.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(c[0], [2.0, 0.5, 3.0])


def test_information_by_hand():
    # Two independent position estimates with variances 1 and 3 (no velocity coupling):
    # fused = (x1/1 + x2/3) / (1 + 1/3), variance 3/4.
    pos = np.array([[0.0, 0.0], [4.0, 8.0]])
    vel = np.zeros((2, 2))
    cov = np.array([[1.0, 0.0, 1.0], [3.0, 0.0, 1.0]])
    p, _, c = make_rule("information")(np.array([0, 0]), 1, pos, vel, cov)
    np.testing.assert_allclose(p, [[1.0, 2.0]])
    np.testing.assert_allclose(c[0, 0], 0.75)


def test_covariance_intersection_weights_by_trace():
    # tr B = 2 and 6: ω = (1/2, 1/6)/(2/3) = (3/4, 1/4); P⁻¹ = ω₁/1 + ω₂/3 on position.
    pos = np.array([[0.0, 0.0], [4.0, 8.0]])
    vel = np.zeros((2, 2))
    cov = np.array([[1.0, 0.0, 1.0], [3.0, 0.0, 3.0]])
    p, _, c = make_rule("covariance-intersection")(np.array([0, 0]), 1, pos, vel, cov)
    info = 0.75 / 1 + 0.25 / 3
    np.testing.assert_allclose(c[0, 0], 1 / info)
    np.testing.assert_allclose(p[0], (0.25 / 3) * np.array([4.0, 8.0]) / info)


def test_closest_by_hand():
    pos = np.array([[0.0, 0.0], [2.0, 4.0], [10.0, 10.0], [7.0, 7.0], [8.0, 8.0]])
    vel = np.arange(10.0).reshape(5, 2)
    cov = np.array([[1.0, 0.0, 2.0], [3.0, 1.0, 4.0], [5.0, 0.0, 5.0], [6, 0, 6], [7, 0, 7]])
    group = np.array([0, 0, 1, 1, 1])
    # group 0: row 1 is nearer; group 1: rows 3 and 4 tie, the first of them wins
    p, v, c = make_rule("closest")(group, 2, pos, vel, cov, np.array([3.0, 1.0, 9.0, 2.0, 2.0]))
    np.testing.assert_array_equal(p, pos[[1, 3]])
    np.testing.assert_array_equal(v, vel[[1, 3]])
    np.testing.assert_array_equal(c, cov[[1, 3]])
    p, _, _ = make_rule("closest")(group, 2, pos, vel, cov)  # no rank: the first row
    np.testing.assert_array_equal(p, pos[[0, 2]])


@settings(max_examples=30, deadline=None)
@given(rule=st.sampled_from(sorted(RULES)), n=st.integers(1, 5), seed=st.integers(0, 9999))
def test_rules_equal_the_full_matrix_formulas(rule, n, seed):
    rng = np.random.default_rng(seed)
    state = rng.normal(0, 10, (n, 4))
    a = rng.uniform(0.5, 5, n)
    c = rng.uniform(0.5, 5, n)
    b = rng.uniform(-0.9, 0.9, n) * np.sqrt(a * c)
    cov = np.column_stack((a, b, c))
    p, v, fc = make_rule(rule)(np.zeros(n, dtype=np.intp), 1, state[:, :2], state[:, 2:], cov)
    x, pc = fuse_literal(rule, list(zip(state, cov, strict=True)))
    np.testing.assert_allclose(np.concatenate((p[0], v[0])), x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fc[0], pc, rtol=1e-9, atol=1e-9)
    assert kalman.covariance_matrix(fc).shape == (1, 4, 4)


@pytest.mark.parametrize("rule", sorted(RULES))
def test_a_single_report_is_returned_unchanged(rule):
    pos, vel = np.array([[1.0, 2.0]]), np.array([[0.5, -0.5]])
    cov = np.array([[2.0, 0.3, 1.0]])
    p, v, c = make_rule(rule)(np.array([0]), 1, pos, vel, cov)
    np.testing.assert_allclose(p, pos)
    np.testing.assert_allclose(v, vel)
    np.testing.assert_allclose(c, cov)


def test_unknown_rule():
    with pytest.raises(ConfigError, match="median"):
        make_rule("median")
