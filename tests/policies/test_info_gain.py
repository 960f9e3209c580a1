import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crnsim.policies import InfoGain, check_policy
from crnsim.policies.base import random_view
from crnsim.policies.info_gain import gain, unknown_precision
from crnsim.scenario import Scenario


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**20), m=st.integers(1, 7), j=st.integers(0, 6), c=st.integers(1, 7))
def test_greedy_is_within_one_minus_one_over_e_of_the_best_set(seed, m, j, c):
    rng = np.random.default_rng(seed)
    view = random_view(rng, n_nodes=m, n_tracks=j, capacity=min(c, m))
    got = InfoGain().select(view, rng)
    assert sorted(set(got.tolist())) == sorted(got.tolist()) and got.size == view.capacity
    best = max(gain(view, list(k)) for k in itertools.combinations(range(m), view.capacity))
    assert gain(view, got) >= (1 - 1 / math.e) * best - 1e-12


def test_greedy_takes_the_largest_gain_first_by_hand():
    # One track with s = 10; node 0 reported σ = 1 (ρ = 1), node 1 σ = 0.5 (ρ = 2).
    from crnsim.policies import VISIBLE, make_view

    view = make_view(t=1, cpi=0, capacity=1, available=np.array([True, True]),
                     track_ids=np.array([0]), ages=np.array([1.0]),
                     visibility=np.array([[VISIBLE], [VISIBLE]], dtype=np.int8),
                     variances=np.array([[1.0], [0.5]]), scenario=Scenario(n_nodes=2, capacity=1),
                     track_variance=np.array([10.0]))  # fmt: skip
    assert InfoGain().select(view, np.random.default_rng(0)).tolist() == [1]
    assert gain(view, [1]) == pytest.approx(math.log(21.0))


def test_unknown_precision_uses_the_mean_or_the_mode():
    assert unknown_precision(Scenario()) == pytest.approx(0.2 / 1.0)  # b/(a−1) = 1
    assert unknown_precision(Scenario(variance_shape=0.5)) == pytest.approx(0.2 / (1 / 1.5))


def test_info_gain_conforms():
    check_policy(InfoGain())
