"""A literal reference for the target process: CPI by CPI, one target object at a time.

It shares no code with ``crnsim.targets``: only the random draws are the same, made from the
scene stream in the order the model documents (the draws of a run's whole history first,
then the motion). Each CPI is the scene step of every live target (move by v·dt, then maybe
turn, then maybe retire; with ``retire_on_exit``, a move out of [0, L]² retires it), then
the births of that CPI, at their birth position (they first move in the next CPI).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Target:
    ident: int
    x: float
    y: float
    vx: float
    vy: float
    steps_left: int  # scene steps until (and including) the one it retires in
    turns: list[bool] = field(default_factory=list)  # one per live CPI, in order
    turn_velocities: list[tuple[float, float]] = field(default_factory=list)
    live_cpis: int = 0


def _velocity(rng: np.random.Generator, n: int, v_min: float, v_max: float) -> list[tuple]:
    speed = rng.uniform(v_min, v_max, n)
    heading = rng.uniform(0.0, 2.0 * math.pi, n)
    return [(s * math.cos(h), s * math.sin(h)) for s, h in zip(speed, heading, strict=True)]


def literal_truth(sc: Any, rng: np.random.Generator) -> dict[tuple[int, int], tuple]:
    """``{(cpi, target id): (x, y, vx, vy)}`` for every live target in every CPI."""
    n_cpi, m = sc.n_cpi, sc.n_nodes
    n_initial = (
        int(rng.poisson(sc.birth_rate / sc.retire_prob)) if sc.initial_scene == "steady" else 0
    )
    births = rng.poisson(sc.birth_rate, n_cpi)
    born = [-1] * n_initial
    for cpi in range(n_cpi):
        born += [cpi] * int(births[cpi])
    n = len(born)
    start = rng.uniform(0.0, sc.region_size, (n, 2))
    vel = _velocity(rng, n, sc.speed_min, sc.speed_max)
    rng.random((n, m))  # visibility, not part of the motion
    rng.gamma(sc.variance_shape, 1.0, (n, m))  # variances, likewise
    steps = rng.geometric(sc.retire_prob, n)
    # Live CPIs of each target if it never left the region: from its first CPI to the one
    # before the scene step it retires in, within the run.
    live = []
    for j in range(n):
        first = max(born[j], 0)
        retire_cpi = born[j] + 1 + int(steps[j]) - 1
        live.append(max(min(retire_cpi - 1, n_cpi - 1) - first + 1, 0))
    draws = rng.random(sum(live))
    turns, r = [], 0
    for j in range(n):
        flags = [bool(u < sc.turn_prob) for u in draws[r : r + live[j]]]
        if born[j] >= 0 and flags:
            flags[0] = False  # no turn in the CPI of its birth
        turns.append(flags)
        r += live[j]
    new_vel = _velocity(rng, sum(map(sum, turns)), sc.speed_min, sc.speed_max)
    k = 0
    targets = []
    for j in range(n):
        t = Target(j, *start[j], *vel[j], steps_left=int(steps[j]), turns=turns[j])
        t.turn_velocities = new_vel[k : k + sum(turns[j])]
        k += sum(turns[j])
        targets.append(t)

    truth: dict[tuple[int, int], tuple] = {}
    alive = [t for t in targets if born[t.ident] < 0]
    pending = [t for t in targets if born[t.ident] >= 0]
    for cpi in range(n_cpi):
        still = []
        for t in alive:  # the scene step: move, turn, retire
            t.x += t.vx * sc.dt
            t.y += t.vy * sc.dt
            t.steps_left -= 1
            if t.steps_left == 0:
                continue  # retires in this step: not live in this CPI
            out = not (0.0 <= t.x <= sc.region_size and 0.0 <= t.y <= sc.region_size)
            if sc.retire_on_exit and out:
                continue
            still.append(t)
        alive = still
        for t in alive:  # turns are drawn per live CPI
            if t.turns[t.live_cpis]:
                t.vx, t.vy = t.turn_velocities.pop(0)
            t.live_cpis += 1
        for t in [t for t in pending if born[t.ident] == cpi]:  # births: live, not moved
            t.turns[0] = False
            t.live_cpis = 1
            alive.append(t)
        for t in alive:
            truth[(cpi, t.ident)] = (t.x, t.y, t.vx, t.vy)
    return truth
