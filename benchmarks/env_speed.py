"""Steps per second of crnsim/NodeSelection-v0 against a random agent, on one core.

Issue 11's goal: >= 5,000 environment steps per second at the paper's defaults. One process,
so one core; the random agent samples the action space (seeded). Three loops are timed:

* ``engine``: :class:`crnsim.engine.episode.Episode` alone, polling nodes 0..C-1: the floor
  the environment cannot beat (the network's own simulation);
* ``env``: :class:`crnsim.envs.NodeSelectionEnv` stepped directly;
* ``gymnasium.make``: the same through ``gymnasium.make`` (its order-enforcing and passive
  checker wrappers), as most training libraries use it.

Each is timed ``--repeats`` times over ``--episodes`` episodes (episode construction
included); the best and median rates are printed. Never pass/fail: the goal is printed
beside the measurement with "met" or "not met".

    python benchmarks/env_speed.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import gymnasium as gym
import numba
import numpy as np

import crnsim
from crnsim.engine.episode import Episode
from crnsim.envs import NodeSelectionEnv

GOAL = 5000.0


def engine_loop(sc: crnsim.Scenario, seeds: list[int]) -> int:
    steps = 0
    first = list(range(min(sc.capacity, sc.n_nodes)))
    for seed in seeds:
        ep = Episode(sc, seed)
        view = ep.reset()
        while view is not None:
            view = ep.step(first)
            steps += 1
    return steps


def env_loop(env: gym.Env, seeds: list[int]) -> int:
    steps = 0
    env.action_space.seed(0)
    for seed in seeds:
        env.reset(seed=seed)
        truncated = False
        while not truncated:
            _, _, _, truncated, _ = env.step(env.action_space.sample())
            steps += 1
    return steps


def measure(loop, repeats: int) -> tuple[float, float]:
    loop()  # load the compiled engine, warm the caches
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        steps = loop()
        rates.append(steps / (time.perf_counter() - start))
    return max(rates), statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one episode, two repeats")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    episodes, repeats = (1, 2) if args.quick else (args.episodes, args.repeats)
    sc = crnsim.Scenario()
    seeds = list(range(episodes))
    print(f"machine: {platform.machine()} {platform.processor() or ''}".rstrip())
    print(f"cores: {os.cpu_count()} (this benchmark uses one)")
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(
        f"python {platform.python_version()}, crnsim {crnsim.__version__}, gymnasium "
        f"{gym.__version__}, numpy {np.__version__}, numba {numba.__version__}"
    )
    print(f"scenario: the paper's defaults (M={sc.n_nodes}, C={sc.capacity}, {sc.n_cpi} CPIs)")
    print(f"{episodes} episodes x {repeats} repeats; steps/s, best and median:")
    env = NodeSelectionEnv(sc)
    made = gym.make("crnsim/NodeSelection-v0")
    rows = [
        ("engine (Episode only)", lambda: engine_loop(sc, seeds)),
        ("env, random agent", lambda: env_loop(env, seeds)),
        ("gymnasium.make, random", lambda: env_loop(made, seeds)),
    ]
    for name, loop in rows:
        best, median = measure(loop, repeats)
        verdict = "" if name.startswith("engine") else (" met" if best >= GOAL else " not met")
        print(f"  {name:<24} {best:8.0f} {median:8.0f}{verdict}")
    print(f"goal: >= {GOAL:.0f} env steps/s on one core (best of the repeats)")


if __name__ == "__main__":
    main()
