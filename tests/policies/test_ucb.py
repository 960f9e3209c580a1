"""UCB1 over nodes: untried arms first, the index formula, the fill rule, the rewards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crnsim.errors import ConfigError
from crnsim.policies import UCB, Reports, View, check_policy, make_policy, make_view
from crnsim.scenario import Scenario

RNG = np.random.default_rng(0)


def _view(t: int, available: list[bool], capacity: int = 2) -> View:
    m = len(available)
    return make_view(
        t=t,
        cpi=4 * t,
        capacity=capacity,
        available=np.array(available),
        track_ids=np.zeros(0, dtype=np.intp),
        ages=np.zeros(0),
        visibility=np.zeros((m, 0), dtype=np.int8),
        variances=np.zeros((m, 0)),
        scenario=Scenario(n_nodes=m, capacity=capacity),
    )


def _reports(t: int, selected: list[int], rows: list[tuple[int, float]], n_tracks: int) -> Reports:
    return Reports(
        t=t,
        selected=np.array(selected, dtype=np.intp),
        node=np.array([k for k, _ in rows], dtype=np.intp),
        track_id=np.arange(len(rows), dtype=np.intp),
        variance=np.array([v for _, v in rows], dtype=float),
        n_tracks=n_tracks,
    )


def _played_twice() -> UCB:
    """Three nodes, C = 2, two update periods; the state is worked out in the comments."""
    ucb = UCB()
    # t = 1: every arm untried (index +inf), so the lowest indices
    assert ucb.select(_view(1, [True] * 3), RNG).tolist() == [0, 1]
    # node 0 reports σ 0.5 and 0.25 (1/σ: 2 + 4), node 1 reports σ 1; 4 FC tracks
    # rewards: node 0 6/4 = 1.5, node 1 1/4 = 0.25
    ucb.observe(_reports(1, [0, 1], [(0, 0.5), (0, 0.25), (1, 1.0)], n_tracks=4))
    # t = 2: node 2 untried first; then node 0 (1.5 + √(2 ln 2)) over node 1 (0.25 + √(2 ln 2))
    assert ucb.select(_view(2, [True] * 3), RNG).tolist() == [2, 0]
    np.testing.assert_allclose(
        ucb.index(2), [1.5 + math.sqrt(2 * math.log(2)), 0.25 + math.sqrt(2 * math.log(2)), np.inf]
    )
    # node 2 reports σ 0.5 of 2 tracks: reward 1; node 0 reports nothing: reward 0
    ucb.observe(_reports(2, [2, 0], [(2, 0.5)], n_tracks=2))
    return ucb


def test_index_hand_checked() -> None:
    ucb = _played_twice()
    assert ucb.counts_.tolist() == [2, 1, 1]
    np.testing.assert_allclose(ucb.mean_reward_, [0.75, 0.25, 1.0])  # node 0: (1.5 + 0) / 2
    # t = 3: 0.75 + √(2 ln 3 / 2), 0.25 + √(2 ln 3), 1.0 + √(2 ln 3)
    expected = [0.75 + math.sqrt(math.log(3)), 0.25 + math.sqrt(2 * math.log(3)), 1.0]
    expected[2] += math.sqrt(2 * math.log(3))
    np.testing.assert_allclose(ucb.index(3), expected)  # ≈ [1.798, 1.732, 2.482]
    assert ucb.select(_view(3, [True] * 3), RNG).tolist() == [2, 0]


def test_fewer_available_than_capacity() -> None:
    ucb = _played_twice()
    # only node 1 (the lowest index) is available: take it, fill with the best other, node 2
    assert ucb.select(_view(3, [False, True, False]), RNG).tolist() == [1, 2]
    # available nodes beat a higher index: node 1 and node 0 over node 2
    assert ucb.select(_view(3, [True, True, False]), RNG).tolist() == [0, 1]


def test_untried_arms_first_even_with_high_means() -> None:
    ucb = UCB()
    ucb.select(_view(1, [True] * 4), RNG)
    ucb.observe(_reports(1, [0, 1], [(0, 1e-6), (1, 1e-6)], n_tracks=1))  # huge rewards
    assert ucb.select(_view(2, [True] * 4), RNG).tolist() == [2, 3]


def test_ties_go_to_lowest_index() -> None:
    ucb = UCB()
    ucb.select(_view(1, [True] * 4, capacity=4), RNG)
    ucb.observe(_reports(1, [0, 1, 2, 3], [], n_tracks=3))  # all reward 0, count 1
    assert ucb.select(_view(2, [True] * 4), RNG).tolist() == [0, 1]


def test_mean_reward() -> None:
    ucb = UCB(reward="mean")
    ucb.select(_view(1, [True] * 3), RNG)
    # node 0: mean of 1/σ = (2 + 4) / 2 = 3; node 1: no rows, 0
    ucb.observe(_reports(1, [0, 1], [(0, 0.5), (0, 0.25)], n_tracks=4))
    np.testing.assert_allclose(ucb.mean_reward_, [3.0, 0.0, 0.0])


def test_sum_reward_with_no_tracks_is_zero() -> None:
    ucb = UCB()
    ucb.select(_view(1, [True] * 2, capacity=1), RNG)
    ucb.observe(_reports(1, [0], [], n_tracks=0))
    assert ucb.counts_.tolist() == [1, 0]
    assert ucb.mean_reward_.tolist() == [0.0, 0.0]


def test_reset_forgets() -> None:
    ucb = _played_twice()
    ucb.reset()
    assert ucb.select(_view(1, [True] * 3), RNG).tolist() == [0, 1]
    assert ucb.counts_.tolist() == [0, 0, 0]


def test_exploration_constant_scales_bonus() -> None:
    ucb = UCB(c=0.0)
    ucb.select(_view(1, [True] * 2, capacity=2), RNG)
    ucb.observe(_reports(1, [0, 1], [(1, 0.5)], n_tracks=1))
    np.testing.assert_allclose(ucb.index(5), [0.0, 2.0])


def test_bad_options() -> None:
    with pytest.raises(ConfigError, match="'max'"):
        UCB(reward="max").select(_view(1, [True] * 2), RNG)
    with pytest.raises(ConfigError, match="'max'"):
        UCB(reward="max").reset()
    with pytest.raises(ConfigError, match="'max'"):
        make_policy("ucb", reward="max")
    with pytest.raises(ConfigError, match="-1"):
        make_policy("ucb", c=-1)


def test_observe_before_select() -> None:
    with pytest.raises(RuntimeError, match="before"):
        UCB().observe(_reports(1, [0], [], n_tracks=1))


def test_conformance() -> None:
    check_policy(UCB())
    check_policy(UCB(c=2.0, reward="mean"))
