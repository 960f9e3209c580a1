"""NodeSelectionEnv bounds its sizes and checks its memory before allocating, and pickles
and deep-copies mid-episode: the copy goes on exactly as the original."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import crnsim
from crnsim.errors import ConfigError

pytest.importorskip("gymnasium", reason="needs gymnasium: pip install 'crnsim[rl]'")

from crnsim.envs import NodeSelectionEnv

SHORT = crnsim.Scenario(n_cpi=120)


@pytest.mark.parametrize("value", [10**9, 100_001, 0, -1, True, 2.0])
def test_max_tracks_out_of_range_is_one_line_before_any_allocation(value):
    with pytest.raises(ConfigError, match="max_tracks: expected an integer from 1 to 100000"):
        NodeSelectionEnv(SHORT, max_tracks=value)


def test_the_environment_checks_its_memory(monkeypatch):
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: 2**20)
    with pytest.raises(ConfigError, match="NodeSelectionEnv's episode needs about"):
        NodeSelectionEnv(SHORT)
    # The observation counts: 10,000 nodes × 100,000 tracks is ~9 GB per observation.
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: 8 * 2**30)
    with pytest.raises(ConfigError, match="needs about"):
        NodeSelectionEnv(crnsim.Scenario(n_nodes=10_000, n_cpi=10), max_tracks=100_000)


def steps(env, n):
    """``n`` steps polling nodes by a fixed rule; their observations, rewards and flags."""
    out = []
    for k in range(n):
        action = np.zeros(env.n_nodes, dtype=np.int8)
        action[[(k + i) % env.n_nodes for i in range(env.capacity)]] = 1
        obs, reward, term, trunc, _ = env.step(action)
        out.append(({key: v.copy() for key, v in obs.items()}, reward, term, trunc))
        if trunc:
            break
    return out


def same(a, b):
    assert len(a) == len(b)
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b, strict=True):
        assert (ra, ta, ua) == (rb, tb, ub)
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_mid_episode_environment_pickles_and_goes_on_the_same(how):
    env = NodeSelectionEnv(SHORT)
    env.reset(seed=4)
    steps(env, 5)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    same(steps(env, 1000), steps(twin, 1000))
    # Both finished: a further step is refused alike; a reset starts afresh in both.
    for e in (env, twin):
        with pytest.raises(RuntimeError, match="call reset"):
            e.step(np.ones(e.n_nodes, dtype=np.int8))
    assert env.reset()[1]["seed"] == twin.reset()[1]["seed"]


def test_a_fresh_and_a_finished_environment_pickle_too():
    env = NodeSelectionEnv(SHORT)
    pickle.loads(pickle.dumps(env)).reset(seed=1)
    empty = NodeSelectionEnv(crnsim.Scenario(n_cpi=1, update_prob=0.0))
    empty.reset(seed=0)
    twin = pickle.loads(pickle.dumps(empty))
    assert twin.step(np.zeros(twin.n_nodes, dtype=np.int8))[3] is True
