"""NodeSelectionEnv: the Gymnasium contract, determinism, and the same numbers as simulate."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

import crnsim
from crnsim.envs import PolicyAgent
from crnsim.errors import ConfigError

gym = pytest.importorskip("gymnasium", reason="needs gymnasium: pip install 'crnsim[rl]'")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from crnsim.envs import NodeSelectionEnv  # noqa: E402

SHORT = crnsim.Scenario(n_cpi=200)


def run(env, agent, seed):
    """One episode: the observations, rewards, flags and infos of every step."""
    obs, info = env.reset(seed=seed)
    if isinstance(agent, PolicyAgent):
        agent.reset(seed)
    out = []
    truncated = False
    while not truncated:
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = env.step(agent(obs))
        assert not terminated
        if isinstance(agent, PolicyAgent):
            agent.observe(info)
        out.append((obs, reward, truncated, info))
    return out


def test_gymnasium_make_runs_an_episode_after_import_crnsim():
    env = gym.make("crnsim/NodeSelection-v0", scenario=SHORT)
    steps = run(env, lambda obs: env.action_space.sample(), seed=1)
    assert len(steps) == env.unwrapped.episode.n_periods > 0
    assert [s[2] for s in steps] == [False] * (len(steps) - 1) + [True]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())


def test_import_crnsim_works_without_gymnasium_and_says_what_the_env_needs():
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import crnsim, crnsim.envs\n"
        "assert not crnsim.envs.register_env()\n"
        "try:\n    crnsim.envs.NodeSelectionEnv\n"
        "except ModuleNotFoundError as exc:\n    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install 'crnsim[rl]'" in out.stdout and not out.stderr


@pytest.mark.parametrize("action", ["multi-binary", "scores"])
@pytest.mark.parametrize("reward", ["gospa", "error", "age"])
def test_check_env_passes(action, reward):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded ages, variances
        check_env(NodeSelectionEnv(SHORT, reward=reward, action=action), skip_render_check=True)


@pytest.mark.parametrize("policy", ["aoi", "ucb", "random", "info-gain", "aoi-journal"])
@pytest.mark.slow
def test_driving_the_env_with_a_policy_reproduces_simulate(policy):
    sc = crnsim.Scenario(n_cpi=600)
    ref = crnsim.simulate(sc, policy, seed=8)
    p = ref.periods
    env = NodeSelectionEnv(sc, action="scores")
    steps = run(env, PolicyAgent(policy, sc, action="scores"), seed=8)
    res = env.episode.result()
    assert res.periods.equals(p) and res.errors.equals(ref.errors)
    assert np.array_equal([-s[1] for s in steps], p["gospa"].to_numpy())
    for key in ("gospa", "gospa_missed", "mean_error", "mean_age", "n_tracks", "cpi"):
        got = np.array([s[3][key] for s in steps])
        assert np.array_equal(got, p[key].to_numpy(), equal_nan=True), key
    # multi-binary loses the policy's order (nodes are polled in index order), nothing else
    env = NodeSelectionEnv(sc)
    run(env, PolicyAgent(policy, sc), seed=8)
    res = env.episode.result().periods
    assert res.drop(columns="selected").equals(p.drop(columns="selected"))
    assert [sorted(s) for s in res["selected"]] == [sorted(s) for s in p["selected"]]


@pytest.mark.parametrize(("reward", "column"), [("error", "mean_error"), ("age", "mean_age")])
def test_the_other_rewards_are_minus_the_periods_mean_error_and_age(reward, column):
    env = NodeSelectionEnv(SHORT, reward=reward)
    steps = run(env, PolicyAgent("aoi", SHORT), seed=3)
    want = -np.nan_to_num(env.episode.result().periods[column].to_numpy(), nan=-0.0)
    assert np.array_equal([s[1] for s in steps], want)


def test_reset_with_a_seed_fixes_the_episode_bit_for_bit():
    env = NodeSelectionEnv(SHORT)
    actions = np.random.default_rng(0).integers(0, 2, (200, SHORT.n_nodes)).astype(np.int8)

    def replay(seed):
        obs, info = env.reset(seed=seed)
        seen = [obs]
        for a in actions[: env.episode.n_periods]:
            obs, reward, _, _, _ = env.step(a)
            seen.append((obs, reward))
        return info["seed"], seen

    from gymnasium.utils.env_checker import data_equivalence

    a, b, c = replay(5), replay(5), replay(6)
    assert data_equivalence(a, b) and not data_equivalence(a, c)
    env.reset(seed=11)
    first, second = env.reset()[1]["seed"], env.reset()[1]["seed"]
    env.reset(seed=11)
    assert [env.reset()[1]["seed"], env.reset()[1]["seed"]] == [first, second]


def test_bad_constructor_arguments_are_one_line_errors_naming_the_argument():
    for kwargs, name in [
        ({"scenario": {"capacity": 3}}, "scenario"),
        ({"max_tracks": 0}, "max_tracks"),
        ({"max_tracks": 2.5}, "max_tracks"),
        ({"reward": "mse"}, "reward"),
        ({"action": "discrete"}, "action"),
    ]:
        with pytest.raises(ConfigError, match=f"^{name}: ") as err:
            NodeSelectionEnv(**kwargs)
        assert "\n" not in str(err.value)


def test_a_bad_action_is_a_value_error_and_a_miscounted_one_is_repaired():
    env = NodeSelectionEnv(SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.ones(3, np.int8))
    with pytest.raises(ValueError, match="0 and 1"):
        env.step(np.full(SHORT.n_nodes, 2))
    avail = env.view.available.copy()
    *_, info = env.step(np.zeros(SHORT.n_nodes, np.int8))
    want = sorted(range(SHORT.n_nodes), key=lambda k: (not avail[k], k))[: SHORT.capacity]
    assert info["repaired"] and info["selected"].tolist() == want
    exact = np.zeros(SHORT.n_nodes, np.int8)
    exact[[0, 3, 4, 9, 14]] = 1
    *_, info = env.step(exact)
    assert not info["repaired"] and info["selected"].tolist() == [0, 3, 4, 9, 14]
    assert env.action_masks().shape == (2 * SHORT.n_nodes,) and env.action_masks().all()
    assert NodeSelectionEnv(SHORT, action="scores").action_masks().shape == (SHORT.n_nodes,)


def test_tracks_beyond_max_tracks_are_dropped_with_a_warning_and_counted():
    env = NodeSelectionEnv(SHORT, max_tracks=2)
    with pytest.warns(RuntimeWarning, match="max_tracks=2"):
        steps = run(env, PolicyAgent("aoi", SHORT), seed=1)
    assert max(s[3]["tracks_dropped"] for s in steps) > 0
    assert all(s[0]["track_mask"].sum() <= 2 for s in steps)


@pytest.mark.slow
@pytest.mark.parametrize("vector", ["sync", "async"])
def test_vector_envs_step_the_same_episodes_as_single_envs(vector):
    seeds = [3, 4]
    sc = crnsim.Scenario(n_cpi=60)

    def make():
        return gym.make("crnsim/NodeSelection-v0", scenario=sc)

    cls = gym.vector.SyncVectorEnv if vector == "sync" else gym.vector.AsyncVectorEnv
    venv = cls([make, make])
    obs, _ = venv.reset(seed=seeds)
    singles = [NodeSelectionEnv(sc) for _ in seeds]
    single_obs = [e.reset(seed=s)[0] for e, s in zip(singles, seeds, strict=True)]
    rng = np.random.default_rng(0)
    n_truncated = 0
    for _ in range(40):  # past the end of the first episodes (about 15 periods each)
        actions = rng.integers(0, 2, (2, sc.n_nodes)).astype(np.int8)
        for k in range(len(singles)):
            assert np.array_equal(obs["ages"][k], single_obs[k]["ages"])
            assert np.array_equal(obs["visibility"][k], single_obs[k]["visibility"])
        obs, reward, _, truncated, info = venv.step(actions)
        for k, env in enumerate(singles):
            if env._done:  # the vector env resets it in this step (next-step autoreset)
                single_obs[k] = env.reset()[0]
                assert reward[k] == 0 and not truncated[k]
                continue
            single_obs[k], r, _, tr, inf = env.step(actions[k])
            assert reward[k] == r and truncated[k] == tr and info["gospa"][k] == inf["gospa"]
            n_truncated += tr
    venv.close()
    assert n_truncated >= 2


def test_a_run_without_an_update_period_is_one_empty_truncating_step():
    env = NodeSelectionEnv(crnsim.Scenario(n_cpi=2, update_prob=0.01))
    obs, info = env.reset(seed=0)
    assert env.view is None and env.observation_space.contains(obs) and info["t"] == 0
    assert env.step(env.action_space.sample())[1:4] == (0.0, False, True)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
