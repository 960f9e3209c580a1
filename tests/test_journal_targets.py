"""The journal's targets (targets kind ``journal``): the compiled step loop against a literal
reference, and the laws it must follow, measured."""

from __future__ import annotations

import math

import numpy as np
import pytest

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.journal_targets import JournalScene, law_of, simulate_journal
from crnsim.model.targets import JournalTargets
from crnsim.targets import simulate_targets
from tests.literal_journal_targets import literal_journal

DT = 0.2


def rows_of(js: JournalScene) -> dict[tuple[int, int], tuple]:
    """``{(cpi, id): (x, y, vx, vy, turning)}`` from the target-major arrays."""
    n_rows = np.maximum(js.last - js.first + 1, 0)
    out = {}
    for j in range(js.born.size):
        for i in range(n_rows[j]):
            r = js.rows_start[j] + i
            out[(int(js.first[j] + i), j)] = (
                *js.position[r].tolist(),
                *js.velocity[r].tolist(),
                bool(js.turning[r]),
            )
    return out


def counts(js: JournalScene, n_cpi: int) -> np.ndarray:
    """Live targets in each CPI."""
    keep = js.last >= js.first
    delta = np.zeros(n_cpi + 1, dtype=np.intp)
    np.add.at(delta, js.first[keep], 1)
    np.add.at(delta, js.last[keep] + 1, -1)
    return np.cumsum(delta[:-1])


@pytest.mark.parametrize(
    ("options", "n_cpi", "dt"),
    [
        ({}, 400, DT),
        (
            {
                "n_sat": 8.0,
                "initial_targets": 2,
                "retire_rate": 0.05,
                "outside_factor": 20.0,
                "min_age": 0.0,
            },
            500,
            0.5,
        ),
        (
            {"region_size": 300.0, "inner": 60.0, "stay_prob": 0.75, "initial_mode": "stationary"},
            300,
            DT,
        ),
        ({"n_sat": 50.0, "initial_targets": 90, "turn_offset": 0.3, "speed_jitter": 0.5}, 200, 1.0),
    ],
)
def test_the_loop_equals_a_literal_step_by_step_reference(options, n_cpi, dt):
    """tests/literal_journal_targets.py moves target dicts step by step, reading the same
    random numbers one at a time: the same targets live in every CPI, at the same positions
    and velocities, in the same mode, with the same chains, exactly."""
    tg = JournalTargets(**options)
    for seed in range(3):
        want = literal_journal(tg, n_cpi, dt, np.random.default_rng(seed))
        js = simulate_journal(tg, n_cpi, dt, np.random.default_rng(seed))
        got = rows_of(js)
        assert got.keys() == want["rows"].keys(), seed
        assert got == want["rows"], seed
        assert js.born.tolist() == [want["born"][j] for j in range(len(want["born"]))]
        assert js.stay_prob.tolist() == [want["p"][j] for j in range(len(want["p"]))]
        assert [tuple(s) for s in js.start.tolist()] == [
            want["start"][j] for j in range(len(want["start"]))
        ]
        # The reference's targets do turn, retire in every zone and are born: the
        # comparison covers every branch.
        assert js.turning.any() and (js.last < n_cpi - 1).any() and (js.born >= 0).any()


def test_the_rows_are_target_major_and_in_cpi_order():
    js = simulate_journal(JournalTargets(), 300, DT, np.random.default_rng(4))
    n_rows = np.maximum(js.last - js.first + 1, 0)
    assert js.rows_start.tolist() == (np.cumsum(n_rows) - n_rows).tolist()
    assert js.position.shape == (n_rows.sum(), 2) == js.velocity.shape
    assert (js.first == np.maximum(js.born, 0)).all()
    # Each row is the last one moved by dt times the velocity it holds (the target turns
    # before it moves).
    for j in range(js.born.size):
        r = slice(js.rows_start[j] + 1, js.rows_start[j] + n_rows[j])
        step = js.position[r] - js.position[js.rows_start[j] : js.rows_start[j] + n_rows[j] - 1]
        assert np.allclose(step, DT * js.velocity[r], atol=1e-9)


def test_one_seed_gives_identical_arrays_whatever_the_first_block():
    tg = JournalTargets()
    a = simulate_journal(tg, 500, DT, np.random.default_rng(11))
    b = simulate_journal(tg, 500, DT, np.random.default_rng(11))
    c = simulate_journal(tg, 500, DT, np.random.default_rng(11), first_block=3)  # many reruns
    for name in JournalScene.__dataclass_fields__:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.array_equal(getattr(a, name), getattr(c, name)), name
    d = simulate_journal(tg, 500, DT, np.random.default_rng(12))
    assert not np.array_equal(a.position[:10], d.position[:10])


def test_a_stream_read_in_blocks_is_the_stream_read_at_once():
    """What makes a rerun with longer blocks begin with the same numbers."""
    g1, g2 = np.random.default_rng(5), np.random.default_rng(5)
    assert np.array_equal(
        np.concatenate((g1.random((7, 2)), g1.random((9, 2)))), g2.random((16, 2))
    )
    assert np.array_equal(
        np.concatenate((g1.standard_normal(5), g1.standard_normal(6))), g2.standard_normal(11)
    )


def test_the_mean_number_alive_settles_near_n_sat():
    """Births at p_s + (N_sat − N)/κ against retirements at r̄ N per second settle at
    N̄ = (p_s + N_sat/κ)/(r̄ + 1/κ): N_sat when every target retires at p_r, less by the
    border's faster retirement. r̄ is measured from where the live targets are; the time
    average over T seconds has sd √(2 Var τ / T), τ = 1/(r̄ + 1/κ) the relaxation time and
    Var = N̄ r̄ τ (births and retirements as Poisson noise)."""
    tg = JournalTargets()
    n_cpi, skip = 12_000, 500  # 2,400 s; the transient lasts a few τ ≈ 9 s
    for seed in range(2):
        js = simulate_journal(tg, n_cpi, DT, np.random.default_rng(seed))
        mean = counts(js, n_cpi)[skip:].mean()
        pos = js.position
        inner = ((pos >= 100.0) & (pos <= 900.0)).all(axis=1).mean()
        inside = ((pos >= 0.0) & (pos <= 1000.0)).all(axis=1).mean()
        r_bar = tg.retire_rate * (inner + 10.0 * (inside - inner) + 100.0 * (1.0 - inside))
        tau = 1.0 / (r_bar + 1.0 / tg.pull_time)
        n_bar = (tg.birth_base + tg.n_sat / tg.pull_time) * tau
        sd = math.sqrt(2.0 * n_bar * r_bar * tau * tau / ((n_cpi - skip) * DT))
        assert abs(mean - n_bar) < 5.0 * sd, (seed, mean, n_bar, sd)
        # N_sat itself, within the border's few percent (documented: about 4% at defaults).
        assert abs(mean - tg.mean_targets) < 0.06 * tg.n_sat, (seed, mean)
        assert tg.mean_targets == pytest.approx(tg.n_sat)


def test_births_follow_the_pull_toward_n_sat():
    """Per step: Poisson(Δt max(0, p_s + (N_sat − N)/κ)) births, N the live targets after
    the step's retirements; the total against its mean, and none while N is over
    N_sat + κ p_s."""
    tg = JournalTargets(n_sat=20.0, initial_targets=45)  # starts over the cut-off
    n_cpi = 20_000
    js = simulate_journal(tg, n_cpi, DT, np.random.default_rng(3))
    live = counts(js, n_cpi)
    born = np.bincount(js.born[js.born >= 0], minlength=n_cpi)
    before = live - born  # still live after the step's retirements
    lam = DT * np.maximum(0.0, tg.birth_base + (tg.n_sat - before) / tg.pull_time)
    z = (born.sum() - lam.sum()) / math.sqrt(lam.sum())
    assert abs(z) < 4.0, z
    over = before > tg.n_sat + tg.pull_time * tg.birth_base
    assert over[:50].all() and born[over].sum() == 0
    for lo, hi in ((0, 17), (17, 19), (19, 22)):  # the rate, N by N (none from 22 on)
        pick = (before >= lo) & (before < hi)
        assert lam[pick].sum() > 50.0, (lo, hi)
        z = (born[pick].sum() - lam[pick].sum()) / math.sqrt(lam[pick].sum())
        assert abs(z) < 4.0, (lo, hi, z)


def chain_counts(js: JournalScene) -> dict[str, float]:
    """Over consecutive rows of each target: straight rows, the turns they start and the
    expected number Σ Δt(1 − p); likewise for turning rows and the ends."""
    n_rows = np.maximum(js.last - js.first + 1, 0)
    target = np.repeat(np.arange(js.born.size), n_rows)
    same = target[1:] == target[:-1]
    before, after = js.turning[:-1][same], js.turning[1:][same]
    p = js.stay_prob[target[:-1][same]]
    return {
        "starts": float(np.count_nonzero(~before & after)),
        "starts_mean": float(np.sum(DT * (1.0 - p[~before]))),
        "ends": float(np.count_nonzero(before & ~after)),
        "ends_mean": float(np.sum(DT * (1.0 - (p[before] - 0.1)))),
    }


def test_each_chain_switches_at_its_rates_times_dt():
    """Off the diagonal, per step: a turn starts with Δt(1 − p), ends with Δt(1 − p + o);
    the counts over all consecutive rows against their means (Poisson-binomial, sd under
    √mean)."""
    js = simulate_journal(JournalTargets(), 6_000, DT, np.random.default_rng(8))
    c = chain_counts(js)
    for key in ("starts", "ends"):
        z = (c[key] - c[f"{key}_mean"]) / math.sqrt(c[f"{key}_mean"])
        assert abs(z) < 4.0, (key, c)


def test_the_share_of_time_turning_is_the_chains_stationary_law():
    """With retirement the same everywhere (so that it is blind to the mode) and each chain
    started in its stationary law, every row turns with (1 − p)/((1 − p) + (1 − p + o)).
    Each target's sum of (turning − that) is one independent sample."""
    tg = JournalTargets(band_factor=1.0, outside_factor=1.0, initial_mode="stationary")
    js = simulate_journal(tg, 8_000, DT, np.random.default_rng(9))
    n_rows = np.maximum(js.last - js.first + 1, 0)
    target = np.repeat(np.arange(js.born.size), n_rows)
    p = js.stay_prob[target]
    share = (1.0 - p) / ((1.0 - p) + (1.1 - p))
    excess = np.bincount(target, weights=js.turning - share, minlength=js.born.size)
    z = excess.sum() / math.sqrt(np.sum(excess**2))
    assert abs(z) < 4.0, z
    assert 0.2 < js.turning.mean() < 0.4  # the random p's average share


def test_no_retirement_before_min_age_and_the_rate_by_zone():
    """A target retires only once more than min_age/Δt steps old, and then with Δt p_r × 1
    in the inner square, × 10 in the band, × 100 outside [0, L]², by where it has moved to.
    With straight flight only (p = 1), the position a target retired at is its last row
    moved once more: each retirement is set against the hazard of every step at risk, per
    zone (the count minus the summed hazard has variance Σ h(1 − h))."""
    tg = JournalTargets(stay_prob=1.0, turn_offset=0.0)
    n_cpi, n_min = 20_000, 5  # 1 s at 0.2 s
    js = simulate_journal(tg, n_cpi, DT, np.random.default_rng(2))
    n_rows = np.maximum(js.last - js.first + 1, 0)
    assert not js.turning.any()
    target = np.repeat(np.arange(js.born.size), n_rows)
    cpi = np.arange(target.size) - js.rows_start[target] + js.first[target]
    at_risk = cpi - js.born[target] > n_min  # survived a step it could have retired in
    gone = (js.last < n_cpi - 1) & (n_rows > 0)
    end = js.rows_start[gone] + n_rows[gone] - 1
    where_gone = js.position[end] + DT * js.velocity[end]
    assert ((js.last + 1 - js.born)[gone] > n_min).all()  # never before min_age
    assert (js.last + 1 - js.born)[gone].min() == n_min + 1  # and from then on

    def zone(pos):
        inner = ((pos >= 100.0) & (pos <= 900.0)).all(axis=1)
        inside = ((pos >= 0.0) & (pos <= 1000.0)).all(axis=1)
        return np.where(inner, 0, np.where(inside, 1, 2))

    hazard = DT * tg.retire_rate * np.array([1.0, 10.0, 100.0])
    z_kept, z_gone = zone(js.position[at_risk]), zone(where_gone)
    for k in range(3):
        h = hazard[k]
        steps = np.count_nonzero(z_kept == k) + np.count_nonzero(z_gone == k)
        retired = np.count_nonzero(z_gone == k)
        assert retired > 30, k  # every zone is measured
        z = (retired - steps * h) / math.sqrt(steps * h * (1.0 - h))
        assert abs(z) < 4.0, (k, retired, steps * h)


def test_new_targets_turns_and_speed_changes_follow_their_laws():
    tg = JournalTargets()
    js = simulate_journal(tg, 6_000, DT, np.random.default_rng(6))
    assert ((js.start >= 100.0) & (js.start <= 900.0)).all()
    n_rows = np.maximum(js.last - js.first + 1, 0)
    first_rows = js.rows_start[(js.born >= 0) & (n_rows > 0)]
    speed = np.hypot(*js.velocity[first_rows].T)  # born this CPI, not yet moved
    assert speed.max() <= tg.speed_max
    assert abs(speed.mean() / tg.speed_max - 0.5) < 4.0 * math.sqrt(1 / 12 / speed.size)
    assert not js.turning[first_rows].any()  # 'straight', as the code starts them
    # A turn's heading change per step: dt ω, ω ~ U[−ω_max, ω_max], the speed kept.
    target = np.repeat(np.arange(js.born.size), n_rows)
    same = target[1:] == target[:-1]
    both = same & js.turning[:-1] & js.turning[1:]
    v0, v1 = js.velocity[:-1][both], js.velocity[1:][both]
    turn = np.angle((v1[:, 0] + 1j * v1[:, 1]) / (v0[:, 0] + 1j * v0[:, 1]))
    assert np.abs(turn).max() <= DT * tg.turn_rate_max + 1e-9
    assert abs(np.abs(turn).mean() / (DT * tg.turn_rate_max) - 0.5) < 0.05
    assert np.allclose(np.hypot(*v0.T), np.hypot(*v1.T))
    # A turn that ends rescales the speed by 1 + 0.1 N(0, 1).
    ends = same & js.turning[:-1] & ~js.turning[1:]
    ratio = np.hypot(*js.velocity[1:][ends].T) / np.hypot(*js.velocity[:-1][ends].T)
    assert abs(ratio.mean() - 1.0) < 4.0 * 0.1 / math.sqrt(ratio.size)
    assert abs(ratio.std() - 0.1) < 0.02


def test_simulate_targets_uses_the_journal_kind_on_its_own_stream():
    sc = Scenario(targets="journal", dt=DT, update_prob=1.0, n_cpi=300, n_nodes=7)
    truth = simulate_targets(sc, np.random.default_rng(0))
    own = np.random.default_rng(0).bit_generator.seed_seq
    child = np.random.SeedSequence(own.entropy, spawn_key=(*own.spawn_key, (1 << 40) + 3))
    js = simulate_journal(sc.components.targets, 300, DT, np.random.default_rng(child))
    assert np.array_equal(truth.position, js.position)
    assert np.array_equal(truth.first, js.first) and np.array_equal(truth.last, js.last)
    assert truth.visible.shape == truth.variance.shape == (js.born.size, 7)
    # The paper's sensing draws from the scene stream, which the journal's targets leave
    # untouched: the first target's visibility is the scene stream's first draws.
    first = np.random.default_rng(0).random((js.born.size, 7)) < 0.2
    assert np.array_equal(truth.visible, first)


def test_a_journal_run_runs_and_its_errors_are_one_line():
    sc = Scenario(targets={"kind": "journal", "n_sat": 10.0}, dt=DT, update_prob=1.0, n_cpi=150)
    run = crnsim.simulate(sc, "aoi", seed=0)
    assert run.summary()["mean_gospa"] > 0
    assert sc.mean_targets == 10.0
    with pytest.raises(ConfigError, match=r"^field 'targets.retire_rate': .*dt = 2 s"):
        law_of(sc.components.targets, 10, 2.0)
    # and before any work: the scenario itself is refused
    with pytest.raises(ConfigError, match=r"^field 'targets.retire_rate': .*dt = 2 s"):
        sc.replace(dt=2.0)
    with pytest.raises(ConfigError, match=r"^field 'targets.retire_rate': .*dt = 2 s"):
        Scenario(targets="journal", dt=2.0)
    with pytest.raises(ConfigError, match="stay_min"):
        law_of(JournalTargets(stay_min=0.0, turn_offset=1.0), 10, 0.6)
    with pytest.raises(ConfigError, match="inner"):
        Scenario(targets={"kind": "journal", "inner": 500.0})
    with pytest.raises(ConfigError, match="stay_prob"):
        Scenario(targets="journal:stay_prob=1.5")
