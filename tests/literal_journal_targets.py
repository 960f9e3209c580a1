"""A literal reference for the journal's targets: step by step, one target (a dict) at a time.

It shares no code with ``crnsim.journal_targets``: only the random numbers are the same,
read one at a time from the five streams in the order docs/model.md gives ("The journal's
targets", "Random numbers"). It follows the journal's code (``targetModel.update``) in
plain words: each step every live target ages, may switch mode, moves, may retire; then the
births of the step are drawn from the number still live, and each new target is live in that
step at its birth position.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def literal_journal(tg: Any, n_cpi: int, dt: float, rng: np.random.Generator) -> dict[str, Any]:
    """``{"rows": {(cpi, id): (x, y, vx, vy, turning)}, "born": {id: cpi}, "p": {id: p},
    "start": {id: (x, y)}}`` for every target live in every CPI."""
    births_s, new_s, steps_s, turns_s, ends_s = rng.spawn(5)
    p_r, n_sat, kappa = tg.retire_rate, tg.n_sat, tg.pull_time
    p_s = p_r * n_sat
    most = p_s + n_sat / kappa  # births per second with nothing alive
    candidates = [int(k) for k in births_s.poisson(dt * most, n_cpi)]
    thin = list(births_s.random(sum(candidates)))
    n_start = round(n_sat) if tg.initial_targets == "n_sat" else tg.initial_targets
    fresh = new_s.random((n_start + sum(candidates), 7))
    size, m = tg.region_size, tg.inner

    def new_target(ident: int) -> dict[str, Any]:
        u = [float(v) for v in fresh[ident]]
        x = m + (size - 2.0 * m) * u[0]
        y = m + (size - 2.0 * m) * u[1]
        heading = 2.0 * math.pi * u[2]
        speed = tg.speed_max * u[3]
        if tg.stay_prob == "random":
            p = 1.0 - (1.0 - tg.stay_min) * 2.0 ** (-tg.stay_spread * u[4])
        else:
            p = tg.stay_prob
        a, b = 1.0 - p, 1.0 - (p - tg.turn_offset)  # rates into and out of a turn
        turning = tg.initial_mode == "stationary" and a + b > 0.0 and u[5] * (a + b) < a
        return {
            "id": ident,
            "x": x,
            "y": y,
            "vx": speed * math.cos(heading),
            "vy": speed * math.sin(heading),
            "p": p,
            "turning": turning,
            "omega": tg.turn_rate_max * (2.0 * u[6] - 1.0),
            "age": 0,  # steps taken
        }

    out: dict[str, Any] = {"rows": {}, "born": {}, "p": {}, "start": {}}

    def add(t: dict[str, Any], cpi: int) -> None:
        out["born"][t["id"]] = cpi
        out["p"][t["id"]] = t["p"]
        out["start"][t["id"]] = (t["x"], t["y"])

    alive = []
    for ident in range(n_start):
        alive.append(new_target(ident))
        add(alive[-1], -1)
    next_id = n_start
    for cpi in range(n_cpi):
        still = []
        for t in alive:
            u_mode, u_retire = float(steps_s.random()), float(steps_s.random())
            t["age"] += 1
            if not t["turning"]:
                if u_mode < dt * (1.0 - t["p"]):
                    t["turning"] = True
                    t["omega"] = tg.turn_rate_max * (2.0 * float(turns_s.random()) - 1.0)
            elif u_mode < dt * (1.0 - (t["p"] - tg.turn_offset)):
                t["turning"] = False
                rescale = 1.0 + tg.speed_jitter * float(ends_s.standard_normal())
                t["vx"] *= rescale
                t["vy"] *= rescale
            if t["turning"]:
                heading = math.atan2(t["vy"], t["vx"]) + dt * t["omega"]
                speed = math.sqrt(t["vx"] * t["vx"] + t["vy"] * t["vy"])
                t["vx"] = speed * math.cos(heading)
                t["vy"] = speed * math.sin(heading)
            t["x"] += dt * t["vx"]
            t["y"] += dt * t["vy"]
            in_region = 0.0 <= t["x"] <= size and 0.0 <= t["y"] <= size
            in_inner = m <= t["x"] <= size - m and m <= t["y"] <= size - m
            if in_inner:
                rate = p_r
            elif in_region:
                rate = p_r * tg.band_factor
            else:
                rate = p_r * tg.outside_factor
            old_enough = t["age"] > tg.min_age / dt + 1e-9  # its age t["age"]·dt > min_age
            if u_retire < dt * rate and old_enough:
                continue  # retires: not live in this CPI
            still.append(t)
        alive = still
        n_live = len(alive)
        for _ in range(candidates[cpi]):
            u = float(thin.pop(0))
            if u * most < p_s + (n_sat - n_live) / kappa:
                alive.append(new_target(next_id))
                add(alive[-1], cpi)
                next_id += 1
        for t in alive:
            out["rows"][(cpi, t["id"])] = (t["x"], t["y"], t["vx"], t["vy"], t["turning"])
    return out
