"""Learn a node-selection policy through the Gymnasium environment, then measure it.

The policy is a linear score over per-node features of the observation
(:func:`crnsim.envs.node_features`): the C nodes with the highest scores are polled
(``action="scores"``). Its weights are learned by the cross-entropy method (numpy only):
each iteration draws a population of weight vectors, runs each through
``crnsim/NodeSelection-v0`` on the iteration's training seeds, and refits the sampling
distribution to the best quarter. The learned policy then runs through ``crnsim.simulate``
(as a :class:`crnsim.envs.AgentPolicy`) on held-out seeds, beside ``random`` and ``aoi``,
and the mean GOSPA of each is printed with a 95% interval over seeds.

    python examples/learn_linear_policy.py            # a few minutes on 2 cores
    python examples/learn_linear_policy.py --quick    # under a minute: a smoke test

Needs ``pip install 'crnsim[rl]'``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import time

import gymnasium as gym
import numpy as np
from scipy import stats

import crnsim
from crnsim.envs import FEATURES, AgentPolicy, LinearAgent


def episode_return(weights: np.ndarray, scenario: crnsim.Scenario, seed: int) -> float:
    """Mean reward per step (minus the mean GOSPA) of one training episode."""
    env = gym.make("crnsim/NodeSelection-v0", scenario=scenario, action="scores")
    agent = LinearAgent(weights)
    obs, _ = env.reset(seed=seed)
    total, steps, truncated = 0.0, 0, False
    while not truncated:
        obs, reward, _, truncated, _ = env.step(agent(obs))
        total += float(reward)
        steps += 1
    env.close()
    return total / max(steps, 1)


def fitness(job: tuple[np.ndarray, crnsim.Scenario, list[int]]) -> float:
    weights, scenario, seeds = job
    return float(np.mean([episode_return(weights, scenario, s) for s in seeds]))


def interval(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of its 95% t-interval."""
    n = values.size
    half = stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n) if n > 1 else np.nan
    return float(values.mean()), float(half)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small run, under a minute")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the search (default 0)")
    args = parser.parse_args()

    if args.quick:
        scenario = crnsim.Scenario(n_cpi=400)
        iterations, population, train_seeds, test_seeds = 3, 8, 1, 5
    else:
        scenario = crnsim.Scenario()  # the paper's Table I: 2000 CPIs, M = 15, C = 5
        iterations, population, train_seeds, test_seeds = 12, 24, 2, 30
    n_elite = max(2, population // 4)
    rng = np.random.default_rng(args.seed)
    mean, std = np.zeros(len(FEATURES)), np.ones(len(FEATURES))
    print(f"crnsim {crnsim.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}")
    print(f"python {platform.python_version()}, {os.cpu_count()} cores, {args.workers} workers")
    print(
        f"cross-entropy method: {iterations} iterations x {population} candidates,\n"
        f"  each scored on {train_seeds} training episode(s) of {scenario.n_cpi} CPIs"
    )
    start = time.perf_counter()
    # Load (or compile) the engine once here, so that the forked workers inherit it.
    episode_return(mean, scenario.replace(n_cpi=50), 0)
    held_out(("aoi", scenario.replace(n_cpi=50), 0))
    with mp.get_context("fork").Pool(args.workers) as pool:
        for it in range(iterations):
            seeds = [100_000 + it * train_seeds + k for k in range(train_seeds)]
            cands = mean + std * rng.standard_normal((population, len(FEATURES)))
            scores = np.array(pool.map(fitness, [(w, scenario, seeds) for w in cands]))
            elite = cands[np.argsort(-scores, kind="stable")[:n_elite]]
            mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.05
            print(
                f"  iteration {it + 1:2d}: best {-scores.max():7.3f} m, "
                f"median {-np.median(scores):7.3f} m (GOSPA)"
            )
        train_time = time.perf_counter() - start

        learned = AgentPolicy(LinearAgent(mean), action="scores", name="learned-linear")
        policies: list[object] = [learned, "random", "aoi"]
        test = list(range(test_seeds))
        jobs = [(p, scenario, s) for p in policies for s in test]
        gospa = np.array(pool.map(held_out, jobs)).reshape(len(policies), len(test))
    print(f"trained in {train_time:.0f} s; weights:")
    for name, w in zip(FEATURES, mean, strict=True):
        print(f"  {name:<12} {w:+.3f}")
    print(f"held-out seeds 0..{test_seeds - 1}: mean GOSPA (m), 95% interval over seeds")
    for name, row in zip(("learned-linear", "random", "aoi"), gospa, strict=True):
        m, h = interval(row)
        print(f"  {name:<15} {m:7.3f} +- {h:.3f}")
    for j, name in ((1, "random"), (2, "aoi")):
        m, h = interval(gospa[0] - gospa[j])
        print(f"  learned - {name:<9} {m:+7.3f} +- {h:.3f} (paired)")


def held_out(job: tuple[object, crnsim.Scenario, int]) -> float:
    """Mean GOSPA of one held-out run through ``simulate``."""
    policy, scenario, seed = job
    return float(crnsim.simulate(scenario, policy, seed=seed).summary()["mean_gospa"])


if __name__ == "__main__":
    main()
