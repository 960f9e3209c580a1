"""crnsim.envs without Gymnasium: action rules, observations, and the agent/policy wrappers."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import crnsim
from crnsim.envs import (
    FEATURES,
    AgentPolicy,
    LinearAgent,
    PolicyAgent,
    observation,
    to_action,
    to_selection,
    view_from,
)
from crnsim.errors import ConfigError
from crnsim.policies import check_policy, random_view


@st.composite
def cases(draw):
    m = draw(st.integers(1, 12))
    c = draw(st.integers(1, m))
    avail = np.array(draw(st.lists(st.booleans(), min_size=m, max_size=m)))
    return m, c, avail


@settings(max_examples=200, deadline=None)
@given(cases(), st.data())
@pytest.mark.slow
def test_a_multi_binary_action_always_polls_c_distinct_nodes_by_the_documented_rule(case, data):
    m, c, avail = case
    bits = np.array(data.draw(st.lists(st.integers(0, 1), min_size=m, max_size=m)), np.int8)
    sel, repaired = to_selection(bits, avail, c, "multi-binary")
    assert sel.shape == (c,) and np.unique(sel).size == c and sel.min() >= 0 and sel.max() < m
    assert repaired == (bits.sum() != c)
    # the rule: chosen first, then available, then lower index
    rank = sorted(range(m), key=lambda k: (-bits[k], not avail[k], k))
    assert sorted(sel.tolist()) == sorted(rank[:c])
    if not repaired:
        assert sel.tolist() == np.flatnonzero(bits).tolist()
    again, _ = to_selection(bits.astype(bool), avail, c, "multi-binary")
    assert np.array_equal(sel, again)


@settings(max_examples=200, deadline=None)
@given(cases(), st.data())
def test_scores_poll_the_c_highest_ties_by_availability_then_index(case, data):
    m, c, avail = case
    scores = np.array(data.draw(st.lists(st.sampled_from([-1.0, 0.0, 0.5, 3.0]), min_size=m,
                                         max_size=m)))  # fmt: skip
    sel, repaired = to_selection(scores, avail, c, "scores")
    rank = sorted(range(m), key=lambda k: (-scores[k], not avail[k], k))
    assert sel.tolist() == rank[:c] and not repaired
    assert np.array_equal(to_selection(to_action(sel, m, "scores"), avail, c, "scores")[0], sel)


@pytest.mark.parametrize(
    ("action", "kind", "match"),
    [
        (np.zeros(4), "multi-binary", r"shape \(5,\)"),
        (np.zeros((5, 1)), "scores", r"shape \(5,\)"),
        (np.array(["a"] * 5), "scores", "dtype"),
        (np.array([0, 1, 2, 0, 1]), "multi-binary", "only 0 and 1"),
        (np.array([0, 0.5, 1, 0, 1]), "multi-binary", "only 0 and 1"),
        (np.array([0, np.nan, 1, 0, 1]), "scores", "finite"),
        ([0, 1, 1, None, 0], "multi-binary", "dtype"),
    ],
)
def test_a_bad_action_is_a_clear_value_error(action, kind, match):
    with pytest.raises(ValueError, match=match):
        to_selection(action, np.ones(5, bool), 2, kind)


def test_an_observation_pads_cuts_and_shows_only_what_the_fc_knows():
    view = random_view(np.random.default_rng(3), n_nodes=6, n_tracks=8, capacity=3)
    obs, dropped = observation(view, 10)
    assert dropped == 0 and obs["track_mask"].tolist() == [1] * 8 + [0, 0]
    assert np.array_equal(obs["ages"][:8], view.ages) and not obs["ages"][8:].any()
    assert np.array_equal(obs["visibility"][:, :8], view.visibility)
    assert not np.isnan(obs["variances"]).any()
    vis = view.visibility == 1
    assert np.array_equal(obs["variances"][:, :8][vis], view.variances[vis])
    assert not obs["variances"][:, :8][~vis].any()
    assert obs["capacity"].tolist() == [3] and obs["t"].tolist() == [view.t]
    assert np.array_equal(obs["track_variance"][:8], view.track_variance)
    back = view_from(obs, view.scenario)
    assert np.array_equal(back.ages, view.ages) and np.array_equal(back.available, view.available)
    assert np.array_equal(back.variances, view.variances, equal_nan=True)
    assert np.array_equal(back.track_variance, view.track_variance)
    cut, dropped = observation(view, 5)
    assert dropped == 3 and np.array_equal(cut["visibility"], view.visibility[:, :5])


def test_a_policy_round_trip_through_agent_and_back_reproduces_simulate():
    sc = crnsim.Scenario(n_cpi=300)
    ref = crnsim.simulate(sc, "aoi", seed=4)
    policy = AgentPolicy(PolicyAgent("aoi", sc, action="scores"), action="scores", name="rt")
    res = crnsim.simulate(sc, policy, seed=4)
    assert res.policy == "rt"
    assert res.periods.equals(ref.periods) and res.errors.equals(ref.errors)


def test_a_linear_agent_is_a_conforming_picklable_policy_that_runs_through_simulate():
    agent = LinearAgent(np.arange(len(FEATURES), dtype=float) - 2)
    policy = AgentPolicy(agent, action="scores", name="lin")
    check_policy(policy)
    twin = pickle.loads(pickle.dumps(policy))
    sc = crnsim.Scenario(n_cpi=200)
    a, b = crnsim.simulate(sc, policy, seed=2), crnsim.simulate(sc, twin, seed=2)
    assert a.periods.equals(b.periods)
    assert not a.periods.equals(crnsim.simulate(sc, "random", seed=2).periods)


def test_bad_wrapper_arguments_are_one_line_errors_naming_them():
    with pytest.raises(ConfigError, match=r"^weights: "):
        LinearAgent([1.0, 2.0])
    with pytest.raises(ConfigError, match=r"^action: "):
        AgentPolicy(LinearAgent(np.zeros(len(FEATURES))), action="binary")
    with pytest.raises(ConfigError, match=r"^max_tracks: "):
        AgentPolicy(LinearAgent(np.zeros(len(FEATURES))), max_tracks=0)
    with pytest.raises(ConfigError, match=r"^agent: "):
        AgentPolicy(3)
    with pytest.raises(ConfigError, match="unknown policy"):
        PolicyAgent("nope")


@pytest.mark.slow
def test_a_learned_agent_runs_through_a_grid_on_worker_processes():
    from crnsim.experiments import Grid, run_grid

    agent = AgentPolicy(LinearAgent(np.linspace(1, -1, len(FEATURES))), action="scores",
                        name="lin")  # fmt: skip
    grid = Grid(crnsim.Scenario(n_cpi=200), [{}], [agent, "aoi"], runs=2, seed=1)
    serial = run_grid(grid, workers=1, progress=False)
    procs = run_grid(grid, workers=2, progress=False)
    assert sorted(set(procs["policy"])) == ["aoi", "lin"]
    assert serial.equals(procs)
