import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crnsim
from crnsim.policies import AoI, make_policy
from crnsim.simulation import stream_seeds, streams


def test_same_seed_same_tables_bit_for_bit():
    sc = crnsim.Scenario(n_cpi=400)
    a, b = (
        crnsim.simulate(sc, "aoi", seed=3, trace=True),
        crnsim.simulate(sc, "aoi", seed=3, trace=True),
    )
    for name in ("periods", "errors", "peaks", "nodes"):
        pd.testing.assert_frame_equal(getattr(a, name), getattr(b, name), check_exact=True)
    for name in a.trace:
        pd.testing.assert_frame_equal(a.trace[name], b.trace[name], check_exact=True)
    c = crnsim.simulate(sc, "aoi", seed=4)
    assert not a.errors["error"].equals(c.errors["error"])


def test_common_random_numbers_across_policies_and_capacities():
    runs = [
        crnsim.simulate(crnsim.Scenario(n_cpi=400, capacity=c), p, seed=9, trace=True)
        for p, c in [("aoi", 5), ("random", 5), ("ucb", 2), ("round-robin", 10)]
    ]
    for r in runs[1:]:
        # Same update periods, same targets, same measurements: only the FC differs.
        assert r.periods["cpi"].tolist() == runs[0].periods["cpi"].tolist()
        assert r.periods["n_targets"].tolist() == runs[0].periods["n_targets"].tolist()
        pd.testing.assert_frame_equal(r.trace["measurements"], runs[0].trace["measurements"])
    assert runs[0].periods["selected"].tolist() != runs[1].periods["selected"].tolist()


def test_policy_object_and_name_agree():
    sc = crnsim.Scenario(n_cpi=300)
    by_name = crnsim.simulate(sc, "aoi", seed=1)
    by_object = crnsim.simulate(sc, AoI(method="greedy-matching"), seed=1)
    pd.testing.assert_frame_equal(by_name.periods, by_object.periods)


def test_full_policy_is_capacity_m():
    r = crnsim.simulate(crnsim.Scenario(n_cpi=300, capacity=2), "full", seed=1)
    assert r.scenario.capacity == 15 and r.scenario.full_feedback
    assert all(len(s) == 15 for s in r.periods["selected"])


def test_tables_have_the_contracted_columns():
    r = crnsim.simulate(crnsim.Scenario(n_cpi=200), trace=True)
    for col in (
        "t",
        "cpi",
        "n_targets",
        "n_tracks",
        "n_missed",
        "mean_age",
        "n_available",
        "selected",
    ):
        assert col in r.periods
    assert list(r.errors.columns) == ["t", "track_id", "error", "age", "x", "y"]
    assert list(r.peaks.columns) == ["t", "track_id", "peak_age"]
    assert list(r.trace["truth"].columns) == ["cpi", "target_id", "x", "y", "vx", "vy"]
    assert list(r.trace["measurements"].columns) == [
        "cpi",
        "node",
        "target_id",
        "zx",
        "zy",
        "variance",
    ]
    assert list(r.trace["node_tracks"].columns) == [
        "cpi",
        "node",
        "target_id",
        "x",
        "y",
        "vx",
        "vy",
        "innovation",
    ]
    assert list(r.trace["flags"].columns) == ["cpi", "node", "flag"]
    assert r.periods["t"].tolist() == list(range(1, len(r.periods) + 1))


def test_flags_in_trace_match_availability():
    r = crnsim.simulate(crnsim.Scenario(n_cpi=300), seed=2, trace=True)
    flags = r.trace["flags"].pivot(index="cpi", columns="node", values="flag").to_numpy()
    for cpi, avail in zip(r.periods["cpi"], r.periods["available"], strict=True):
        assert np.flatnonzero(flags[cpi]).tolist() == avail


scenarios = st.fixed_dictionaries(
    {
        "n_nodes": st.integers(1, 8),
        "capacity": st.integers(1, 10),
        "n_cpi": st.integers(1, 150),
        "birth_rate": st.floats(0.0, 0.5),
        "retire_prob": st.floats(0.005, 0.2),
        "observe_prob": st.floats(0.0, 1.0),
        "update_prob": st.floats(0.05, 1.0),
        "flag_hold": st.integers(1, 5),
        "fusion": st.sampled_from(["mean", "information", "covariance-intersection"]),
        "age_unit": st.sampled_from(["update", "cpi"]),
        "between_updates": st.sampled_from(["hold", "predict"]),
        "timeout_unit": st.sampled_from(["cpi", "update"]),
        "initial_scene": st.sampled_from(["steady", "empty"]),
        "retire_on_exit": st.booleans(),
    }
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kw=scenarios,
    policy=st.sampled_from(["aoi", "ucb", "random", "round-robin", "full"]),
    method=st.sampled_from(
        ["greedy-matching", "hungarian", "coverage", "coverage-greedy", "additive"]
    ),
    seed=st.integers(0, 2**20),
)
def test_invariants(kw, policy, method, seed):
    sc = crnsim.Scenario(**kw)
    pol = make_policy(policy, method if policy == "aoi" else None)
    r = crnsim.simulate(sc, pol, seed=seed, trace=True)
    n_sel = sc.n_nodes if policy == "full" else min(sc.capacity, sc.n_nodes)
    for sel in r.periods["selected"]:
        assert len(sel) == n_sel == len(set(sel))
        assert all(0 <= k < sc.n_nodes for k in sel)
    assert (r.errors["age"] >= 1).all() and (r.peaks["peak_age"] >= 1).all()
    assert (r.errors["error"] >= 0).all()
    assert (r.periods["n_missed"] <= r.periods["n_targets"]).all()
    assert (r.periods["n_missed"] >= r.periods["n_unobservable"]).all()
    # No FC track without a report: every tracked id was measured by some node by then.
    first_meas = r.trace["measurements"].groupby("target_id")["cpi"].min()
    cpi_of_t = dict(zip(r.periods["t"], r.periods["cpi"], strict=True))
    seen = r.errors.assign(cpi=r.errors["t"].map(cpi_of_t))
    assert (seen["cpi"].to_numpy() >= first_meas.reindex(seen["track_id"]).to_numpy()).all()
    if sc.age_unit == "update":
        assert (r.errors["age"] <= r.errors["t"]).all()
    # Every node's track of one target retires in the same CPI, so no node reports a track
    # the FC has already retired (the FC ignores such reports; MODEL.md's step 7 would
    # otherwise restart them).
    last = r.trace["node_tracks"].groupby(["target_id", "node"])["cpi"].max()
    assert (last.groupby("target_id").nunique() == 1).all()


def test_streams_are_independent_children_of_one_seed():
    a, b = streams(5), streams(5)
    assert a["scene"].random() == b["scene"].random()
    assert a["scene"].random() != a["noise"].random()
    # spawned children of SeedSequence(seed), not SeedSequence(seed + i): with those, seed
    # 5's schedule would be seed 6's scene, and neighbouring runs would share streams
    for i, child in enumerate(stream_seeds(5).values()):
        assert (child.entropy, child.spawn_key) == (5, (i,))
    draws = {(s, name): g.random() for s in (5, 6) for name, g in streams(s).items()}
    assert len(set(draws.values())) == len(draws)


@pytest.mark.slow
def test_full_feedback_missed_targets_reach_the_analytic_floor():
    # Under full feedback missed == unobservable (test_fusion_center); its long-run mean is
    # N̄(1 − p_o)^M ≈ 0.70 (sd of a 6-run mean of 8000 CPIs ≈ sqrt(0.7·400/48000) ≈ 0.08).
    sc = crnsim.Scenario(capacity=15, n_cpi=8000)
    means = [crnsim.simulate(sc, "aoi", seed=s).periods["n_missed"].mean() for s in range(6)]
    assert abs(np.mean(means) - sc.unobservable_floor) < 0.35


def test_ecdf_is_a_time_average_of_per_period_fractions():
    errors = pd.DataFrame(
        {"t": [1, 1, 2], "track_id": [0, 1, 0], "error": [1.0, 3.0, 10.0], "age": 1.0}
    )
    r = crnsim.RunResult(
        crnsim.Scenario(), "x", 0, pd.DataFrame(), errors, pd.DataFrame(), pd.DataFrame()
    )
    # Period 1: fractions under 2 m = 1/2, period 2: 0; mean 1/4.
    np.testing.assert_allclose(r.ecdf([0.0, 2.0, 5.0, 20.0]), [0.0, 0.25, 0.5, 1.0])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(1, 6), st.floats(0.0, 80.0, allow_nan=False)), min_size=1, max_size=40
    ),
    st.lists(st.one_of(st.floats(-1.0, 90.0), st.just(float("nan"))), max_size=8),
)
def test_error_ecdf_is_the_mean_over_periods_of_each_periods_fraction(rows, thresholds):
    # By hand: per period with tracks, the fraction with error < x; then the plain mean.
    from crnsim.metrics import error_ecdf

    errors = pd.DataFrame(rows, columns=["t", "error"])
    x = np.array([*thresholds, 0.0, 1e9], dtype=float)
    want = [
        np.mean([np.mean(g["error"].to_numpy() < xi) for _, g in errors.groupby("t")]) for xi in x
    ]
    got = error_ecdf(errors, x)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert got[-2] == 0.0 and got[-1] == 1.0


class Spawner:
    """A user policy that draws from a child of its stream (Generator.spawn advances the
    stream's SeedSequence): two members of a group must not share it."""

    name = "spawner"

    def select(self, view, rng):
        child = rng.spawn(1)[0]
        return child.permutation(view.n_nodes)[: view.capacity]


def test_members_of_a_group_do_not_share_their_policy_streams_seed():
    from crnsim.simulation import simulate_group

    a, b = crnsim.Scenario(n_cpi=300), crnsim.Scenario(n_cpi=300, capacity=3)
    group = simulate_group([a, b], [Spawner(), Spawner()], 7)
    for sc, got in zip((a, b), group, strict=True):
        alone = crnsim.simulate(sc, Spawner(), seed=7)
        assert got.periods.equals(alone.periods)
