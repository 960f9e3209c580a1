import numpy as np
import pandas as pd
import pytest

from crnsim.scenario import Scenario
from crnsim.targets import simulate_targets


def history(seed=0, **kw):
    return simulate_targets(Scenario(**kw), np.random.default_rng(seed))


@pytest.mark.parametrize("dt", [1.0, 2.0, 0.5])
def test_rows_follow_the_motion_law(dt):
    """Speeds are in m/s, a CPI lasts dt s: a target moves speed · dt per CPI."""
    h = history(1, n_cpi=500, dt=dt)
    sc = Scenario(n_cpi=500, dt=dt)
    tt = h.truth_table().sort_values(["target_id", "cpi"])
    for _, g in tt.groupby("target_id"):
        pos, vel = g[["x", "y"]].to_numpy(), g[["vx", "vy"]].to_numpy()
        assert np.all(np.diff(g["cpi"]) == 1)
        # Each CPI moves by the velocity held after the previous CPI's turn.
        np.testing.assert_allclose(np.diff(pos, axis=0), vel[:-1] * sc.dt, atol=1e-9)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        assert np.all((speed >= 1.0 - 1e-12) & (speed <= 5.0 + 1e-12))
        step = np.hypot(*np.diff(pos, axis=0).T)  # metres per CPI
        np.testing.assert_allclose(step, speed[:-1] * dt, rtol=1e-9)


def test_births_are_in_the_region_and_ids_are_never_reused():
    h = history(2, n_cpi=1000)
    born = h.born >= 0
    first_rows = h.rows_start[born & (h.n_rows > 0)]
    p = h.position[first_rows]
    assert np.all((p >= 0) & (p <= 1000))
    assert np.all(np.diff(h.born) >= 0)  # ids in order of birth
    tt = h.truth_table()
    assert not tt.duplicated(["cpi", "target_id"]).any()


def test_initial_scene_options():
    empty = history(3, initial_scene="empty", n_cpi=50)
    assert (empty.born >= 0).all()
    steady = history(3, n_cpi=50)
    assert (steady.born == -1).sum() > 5


def test_retire_on_exit_keeps_every_live_row_inside():
    h = history(4, retire_on_exit=True, n_cpi=3000, region_size=200.0)
    p = h.position
    assert np.all((p >= 0) & (p <= 200.0))
    # Without the option targets fly out of a small region.
    h2 = history(4, n_cpi=3000, region_size=200.0)
    assert ((h2.position < 0) | (h2.position > 200.0)).any()


def test_turn_rate():
    h = history(5, n_cpi=5000, turn_prob=0.05)
    tt = h.truth_table().sort_values(["target_id", "cpi"])
    same_target = np.diff(tt["target_id"].to_numpy()) == 0
    changed = (np.diff(tt[["vx", "vy"]].to_numpy(), axis=0) != 0).any(axis=1)
    # Rows after the first of each target turn with probability p_t (birth rows excluded).
    rate = changed[same_target].mean()
    n = same_target.sum()
    assert abs(rate - 0.05) < 4 * np.sqrt(0.05 * 0.95 / n)


@pytest.mark.slow
def test_mean_live_targets_is_birth_over_retire():
    # The live count is stationary Poisson(N̄ = p_s/p_r = 20) with correlation time
    # 1/p_r = 200 CPIs; the mean over 10 runs of 20 000 CPIs has sd ≈ sqrt(20·400/2e5) ≈ 0.2.
    means = [history(s, n_cpi=20_000).count_per_cpi().mean() for s in range(10)]
    assert abs(np.mean(means) - 20.0) < 0.8


@pytest.mark.slow
def test_unobservable_targets_match_the_analytic_floor():
    # N̄ (1 − p_o)^M = 20 · 0.8^15 ≈ 0.70; sd of the 10-run mean ≈ sqrt(0.7·400/2e5) ≈ 0.04.
    sc = Scenario(n_cpi=20_000)
    means = []
    for s in range(10):
        h = simulate_targets(sc, np.random.default_rng(s))
        means.append(h.count_per_cpi(~h.visible.any(axis=1)).mean())
    assert abs(np.mean(means) - sc.unobservable_floor) < 0.16


def test_lifetimes_are_geometric():
    h = history(6, n_cpi=20_000, initial_scene="empty")
    # Born well before the end (P(life > 3000) = e^-15), so censoring does not bias the mean.
    done = (h.born >= 0) & (h.born < 17_000)
    assert (h.last[done] < 20_000 - 1).all()
    life = h.retired[done] - h.born[done]  # scene steps taken, Geometric(p_r)
    n = done.sum()
    assert abs(life.mean() - 200.0) < 4 * 200.0 / np.sqrt(n)


def test_a_target_is_not_live_in_the_cpi_it_retires():
    """Retiring is part of a scene step: a target born in CPI b that retires at its first
    step (CPI b + 1) is live in b only, which happens with probability p_r."""
    h = history(3, n_cpi=4000, initial_scene="empty", retire_prob=0.5, birth_rate=0.5)
    done = (h.born >= 0) & (h.born < 3990)
    n_rows = h.n_rows[done]
    assert n_rows.min() == 1
    frac = (n_rows == 1).mean()
    assert abs(frac - 0.5) < 5 * np.sqrt(0.25 / done.sum())
    assert (h.retired[done] == h.last[done] + 1).all()
    tt = h.truth_table()
    dead = pd.DataFrame({"target_id": np.flatnonzero(done), "cpi": h.retired[done]})
    assert dead.merge(tt, on=["target_id", "cpi"]).empty  # no row in its retirement CPI


@pytest.mark.parametrize(
    "kw",
    [
        {"n_cpi": 600},
        {"n_cpi": 400, "dt": 2.0, "turn_prob": 0.05},
        {"n_cpi": 500, "initial_scene": "empty", "retire_on_exit": True, "region_size": 300.0},
        {"n_cpi": 300, "retire_prob": 0.2, "birth_rate": 0.8},
    ],
)
def test_the_target_process_equals_a_literal_cpi_by_cpi_reference(kw):
    """tests/literal_targets.py moves target objects CPI by CPI (sharing no code with
    crnsim.targets, only the documented draws): the same live targets in every CPI, at the
    same positions and velocities."""
    from tests.literal_targets import literal_truth

    sc = Scenario(**kw)
    for seed in range(3):
        want = literal_truth(sc, np.random.default_rng(seed))
        tt = simulate_targets(sc, np.random.default_rng(seed)).truth_table()
        got = {
            (c, j): (x, y, vx, vy)
            for c, j, x, y, vx, vy in tt[["cpi", "target_id", "x", "y", "vx", "vy"]].itertuples(
                index=False
            )
        }
        assert got.keys() == want.keys(), seed
        diff = max(np.max(np.abs(np.subtract(got[k], want[k]))) for k in want)
        assert diff <= 1e-9 * sc.region_size, (seed, diff)
