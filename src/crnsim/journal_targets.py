"""The journal's ground truth (targets kind ``journal``): a sequential process, step by step.

Births depend on how many targets are live, so the history is made in one compiled loop over
the steps (CPIs), not in a vectorized pass. Each step, in this order (docs/model.md, "The
journal's targets"): every live target, in id order, (1) ages one step, (2) may switch mode
by its own chain (straight → turning draws a turn rate; turning → straight rescales the
speed), (3) moves by its mode (turning: the heading first), (4) may retire, by where it now
is; then Poisson(Δt (p_s + (N_sat − N)/κ)) targets are born, N the targets still live. A new
target is live in the CPI of its birth, at its birth position, and first moves in the next.

**Random numbers.** Five streams are spawned, in this order, from the component's own
stream (``Generator.spawn(5)``); each is read front to back:

1. *births*: ``poisson(λ_max, n_cpi)``, K_n candidates per step with λ_max = Δt (p_s + N_sat/κ),
   then ``random(ΣK)``: candidate i of step n is born iff u_i (p_s + N_sat/κ) <
   p_s + (N_sat − N)/κ (thinning: the births are Poisson(Δt max(0, p_s + (N_sat − N)/κ))).
2. *new*: ``random((n_ids, 7))``, one row per target id (the initial scene first, then the
   births in order): x, y, heading, speed, the chain's U, the initial mode, the initial turn
   rate.
3. *steps*: ``random((·, 2))``, one row per (live target, step), in step then id order: the
   mode switch's uniform, the retirement's uniform.
4. *turns*: ``random(·)``, one per start of a turn (its rate).
5. *ends*: ``standard_normal(·)``, one per end of a turn (the speed's rescale).

The three streams whose length the process decides are drawn in blocks; a run that needs more
is run again with longer blocks, which begin with the same numbers (a stream read further is
the same stream), so one seed gives one result, bit for bit, whatever the first block sizes.
Memory grows with the target ids and the live target-steps.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit
from crnsim.model.targets import JournalTargets

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: The law's constants, as the compiled loop reads them.
Law = namedtuple(
    "Law",
    "dt n_cpi n_init birth_base n_sat pull_time size inner retire band outside min_steps "
    "speed_max jitter turn_max stay_fixed stay_min spread offset stationary",
)

#: Per target id: birth CPI, last live CPI, birth position, p, (x, y, vx, vy), turn rate,
#: turning, steps taken.
Pool = namedtuple("Pool", "born last start stay state omega turning age")
#: The rows, step-major: target id, CPI, (x, y, vx, vy), turning.
Rows = namedtuple("Rows", "id cpi state turn")
#: The blocks of the streams read per step: (·, 2) step uniforms, turn starts, turn ends.
Draws = namedtuple("Draws", "steps turns ends")

#: What the loop ran out of (0: nothing, it finished).
_DONE, _STEPS, _TURNS, _ENDS = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class JournalScene:
    """The journal's ground truth of one run, target-major as :class:`~crnsim.targets.
    TargetHistory` stores it, with what only this kind has.

    Attributes
    ----------
    born, first, last, rows_start : (N,) int
        As in ``TargetHistory`` (``born`` −1 for the initial scene).
    start : (N, 2) float
        Each target's birth position (m).
    position, velocity : (R, 2) float
        After the scene step of each live CPI.
    turning : (R,) bool
        Whether the target is turning after that step.
    stay_prob : (N,) float
        Each target's p (its chain [[p, 1 − p], [1 − (p − o), p − o]] per second).
    """

    born: IntArray
    first: IntArray
    last: IntArray
    rows_start: IntArray
    start: FloatArray
    position: FloatArray
    velocity: FloatArray
    turning: BoolArray
    stay_prob: FloatArray


def law_of(tg: JournalTargets, n_cpi: int, dt: float) -> Law:
    """The constants of ``tg``'s law for a run of ``n_cpi`` steps of ``dt`` seconds."""
    tg.check_step(dt)
    fixed = tg.stay_prob if isinstance(tg.stay_prob, float) else -1.0
    return Law(
        float(dt),
        int(n_cpi),
        tg.n_initial,
        tg.birth_base,
        tg.n_sat,
        tg.pull_time,
        tg.region_size,
        tg.inner,
        tg.retire_rate,
        tg.band_factor,
        tg.outside_factor,
        # "Older than min_age", counted in whole steps: 1 s at 0.2 s is 5 steps exactly.
        math.floor(tg.min_age / dt + 1e-9),
        tg.speed_max,
        tg.speed_jitter,
        tg.turn_rate_max,
        float(fixed),
        tg.stay_min,
        tg.stay_spread,
        tg.turn_offset,
        tg.initial_mode == "stationary",
    )


def simulate_journal(
    tg: JournalTargets,
    n_cpi: int,
    dt: float,
    rng: np.random.Generator,
    *,
    first_block: int | None = None,
) -> JournalScene:
    """The ground truth of ``n_cpi`` steps of ``dt`` seconds from the stream ``rng``.

    ``first_block`` sets the first length of the step stream's block (tests: the result does
    not depend on it); by default about 1.25 times the expected live target-steps.
    """
    law = law_of(tg, n_cpi, dt)
    births, new, steps, turns, ends = rng.spawn(5)
    top = law.birth_base + law.n_sat / law.pull_time  # births per second with none live
    candidates = births.poisson(dt * top, n_cpi).astype(np.intp)
    thin = births.random(int(candidates.sum()))
    n_ids = law.n_init + int(candidates.sum())
    fresh = new.random((n_ids, 7))
    live = max(tg.mean_targets, law.n_init)
    size = first_block if first_block is not None else int(1.25 * n_cpi * (live + 3.0)) + 64
    step_u = steps.random((max(size, 1), 2))
    turn_u = turns.random(max(size // 8, 1))
    end_n = ends.standard_normal(max(size // 8, 1))
    while True:
        draws = Draws(step_u, turn_u, end_n)
        pool = _pool(n_ids)
        rows = _rows(step_u.shape[0] + n_ids)  # a row per step row used, or per birth
        status, n_ids_used, n_rows = _run(law, candidates, thin, fresh, draws, pool, rows)
        if status == _DONE:
            break
        # Read the stream that ran out further: the same numbers first, then more.
        if status == _STEPS:
            step_u = np.concatenate((step_u, steps.random(step_u.shape)))
        elif status == _TURNS:
            turn_u = np.concatenate((turn_u, turns.random(turn_u.size)))
        else:
            end_n = np.concatenate((end_n, ends.standard_normal(end_n.size)))
    k = n_ids_used
    born, last, start, stay = pool.born[:k], pool.last[:k], pool.start[:k], pool.stay[:k]
    first = np.maximum(born, 0)
    n_rows_of = np.maximum(last - first + 1, 0)
    rows_start = (np.cumsum(n_rows_of) - n_rows_of).astype(np.intp)
    position, velocity, turning = _target_major(
        rows_start, first, rows.id[:n_rows], rows.cpi[:n_rows], rows.state, rows.turn
    )
    return JournalScene(born, first, last, rows_start, start, position, velocity, turning, stay)


def _pool(n: int) -> Pool:
    return Pool(
        np.empty(n, dtype=np.intp),
        np.empty(n, dtype=np.intp),
        np.empty((n, 2)),
        np.empty(n),
        np.empty((n, 4)),
        np.empty(n),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.intp),
    )


def _rows(n: int) -> Rows:
    return Rows(
        np.empty(n, dtype=np.intp),
        np.empty(n, dtype=np.intp),
        np.empty((n, 4)),
        np.empty(n, dtype=np.bool_),
    )


@njit
def _run(
    law: Law,
    candidates: IntArray,
    thin: FloatArray,
    fresh: FloatArray,
    draws: Draws,
    pool: Pool,
    rows: Rows,
) -> tuple[int, int, int]:
    """The step loop, filling ``pool`` (per target id) and ``rows`` (step-major). Returns
    (status, target ids, rows); status ≠ 0 names the stream that ran out, and the rest is
    then incomplete. (The step of one target is written out here: numba calls a function
    that takes arrays at a cost several times that of the step itself.)"""
    steps, turns, ends = draws.steps, draws.turns, draws.ends
    stay, state, omega, turning, age = pool.stay, pool.state, pool.omega, pool.turning, pool.age
    row_id, row_cpi, row_state, row_turn = rows
    dt = law.dt
    live = np.empty(fresh.shape[0], dtype=np.intp)
    n_live = n_ids = n_rows = 0
    s = t = e = c = 0  # the next step row, turn start, turn end, candidate birth
    for _ in range(law.n_init):
        _birth(law, n_ids, -1, fresh, pool)
        live[n_live] = n_ids
        n_live += 1
        n_ids += 1
    for n in range(law.n_cpi):
        kept = 0
        for i in range(n_live):
            j = live[i]
            if s == steps.shape[0]:
                return _STEPS, n_ids, n_rows
            u_mode, u_retire = steps[s, 0], steps[s, 1]
            s += 1
            age[j] += 1
            p = stay[j]
            if not turning[j]:  # the chain: a turn may start ...
                if u_mode < dt * (1.0 - p):
                    if t == turns.shape[0]:
                        return _TURNS, n_ids, n_rows
                    turning[j] = True
                    omega[j] = law.turn_max * (2.0 * turns[t] - 1.0)
                    t += 1
            elif u_mode < dt * (1.0 - (p - law.offset)):  # ... or end
                if e == ends.shape[0]:
                    return _ENDS, n_ids, n_rows
                turning[j] = False
                scale = 1.0 + law.jitter * ends[e]
                e += 1
                state[j, 2] *= scale
                state[j, 3] *= scale
            if turning[j]:  # the heading turns first, then the target moves
                heading = math.atan2(state[j, 3], state[j, 2]) + dt * omega[j]
                speed = math.sqrt(state[j, 2] * state[j, 2] + state[j, 3] * state[j, 3])
                state[j, 2] = speed * math.cos(heading)
                state[j, 3] = speed * math.sin(heading)
            state[j, 0] += dt * state[j, 2]
            state[j, 1] += dt * state[j, 3]
            factor = _factor(law, state[j, 0], state[j, 1])
            if u_retire < dt * law.retire * factor and age[j] > law.min_steps:
                pool.last[j] = n - 1
                continue
            live[kept] = j
            kept += 1
            row_id[n_rows], row_cpi[n_rows], row_turn[n_rows] = j, n, turning[j]
            for k in range(4):
                row_state[n_rows, k] = state[j, k]
            n_rows += 1
        n_live = kept
        room = law.birth_base + (law.n_sat - n_live) / law.pull_time
        top = law.birth_base + law.n_sat / law.pull_time
        for _ in range(candidates[n]):
            if thin[c] * top < room:
                _birth(law, n_ids, n, fresh, pool)
                live[n_live] = n_ids
                n_live += 1
                n_rows = _record(n_rows, n_ids, n, pool, rows)
                n_ids += 1
            c += 1
    return _DONE, n_ids, n_rows


@njit
def _factor(law: Law, x: float, y: float) -> float:
    """The retirement rate's factor at (x, y): 1 in the inner square, the band's inside
    [0, L]^2, the outside's beyond. (No chained comparisons: numba compiles them to far
    slower code.)"""
    lo, hi, size = law.inner, law.size - law.inner, law.size
    if x >= lo and x <= hi and y >= lo and y <= hi:
        return 1.0
    if x >= 0.0 and x <= size and y >= 0.0 and y <= size:
        return law.band
    return law.outside


@njit
def _birth(law: Law, j: int, cpi: int, fresh: FloatArray, pool: Pool) -> None:
    """Target ``j``, born in ``cpi`` (−1: the initial scene), from its row of ``fresh``."""
    u = fresh[j]
    width = law.size - 2.0 * law.inner
    x, y = law.inner + width * u[0], law.inner + width * u[1]
    heading = 2.0 * math.pi * u[2]
    speed = law.speed_max * u[3]
    p = law.stay_fixed
    if p < 0.0:
        p = 1.0 - (1.0 - law.stay_min) * 2.0 ** (-law.spread * u[4])
    pool.born[j], pool.last[j] = cpi, law.n_cpi - 1
    pool.start[j, 0], pool.start[j, 1] = x, y
    pool.state[j, 0], pool.state[j, 1] = x, y
    pool.state[j, 2] = speed * math.cos(heading)
    pool.state[j, 3] = speed * math.sin(heading)
    pool.stay[j] = p
    # The stationary law of the chain: turning with (1 − p)/((1 − p) + (1 − p + o)).
    into, out = 1.0 - p, 1.0 - (p - law.offset)
    pool.turning[j] = law.stationary and into + out > 0.0 and u[5] * (into + out) < into
    pool.omega[j] = law.turn_max * (2.0 * u[6] - 1.0)


@njit
def _record(r: int, j: int, cpi: int, pool: Pool, rows: Rows) -> int:
    """Row ``r`` (step-major): target ``j`` in ``cpi``; returns the next row."""
    rows.id[r], rows.cpi[r], rows.turn[r] = j, cpi, pool.turning[j]
    for k in range(4):
        rows.state[r, k] = pool.state[j, k]
    return r + 1


@njit
def _target_major(
    rows_start: IntArray,
    first: IntArray,
    row_id: IntArray,
    row_cpi: IntArray,
    row_state: FloatArray,
    row_turn: BoolArray,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """The step-major rows in target-major order: target j's CPI c goes to row
    rows_start[j] + c − first[j]."""
    n = row_id.shape[0]
    position = np.empty((n, 2))
    velocity = np.empty((n, 2))
    turning = np.empty(n, dtype=np.bool_)
    for r in range(n):
        j = row_id[r]
        k = rows_start[j] + row_cpi[r] - first[j]
        position[k, 0], position[k, 1] = row_state[r, 0], row_state[r, 1]
        velocity[k, 0], velocity[k, 1] = row_state[r, 2], row_state[r, 3]
        turning[k] = row_turn[r]
    return position, velocity, turning


__all__ = ["JournalScene", "Law", "law_of", "simulate_journal"]
