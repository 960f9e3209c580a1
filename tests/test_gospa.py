"""GOSPA against a brute-force definition, Stone Soup's implementation, and in runs."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import crnsim
from crnsim.gospa import gospa, gospa_parts


def brute_force(x, y, c, p):
    """min over partial assignments of pairs closer than c (EXTENSIONS.md §5, literally)."""
    n, m = len(x), len(y)
    best = math.inf
    for k in range(min(n, m) + 1):
        for xi in itertools.combinations(range(n), k):
            for yj in itertools.permutations(range(m), k):
                d = [float(np.linalg.norm(x[a] - y[b])) for a, b in zip(xi, yj, strict=True)]
                if all(v < c for v in d):
                    best = min(best, sum(v**p for v in d) + c**p / 2 * (n + m - 2 * k))
    return best ** (1 / p)


points = st.integers(0, 5).flatmap(
    lambda n: st.lists(st.tuples(st.floats(0, 200), st.floats(0, 200)), min_size=n, max_size=n)
)


@settings(max_examples=80, deadline=None)
@given(x=points, y=points, c=st.sampled_from([10.0, 50.0, 400.0]), p=st.sampled_from([1.0, 2.0]))
def test_gospa_is_the_definition(x, y, c, p):
    xa, ya = np.array(x).reshape(-1, 2), np.array(y).reshape(-1, 2)
    assert gospa(xa, ya, c, p) == pytest.approx(brute_force(xa, ya, c, p), rel=1e-9, abs=1e-9)


def test_parts_by_hand():
    # One pair 3-4-5 apart, one target 200 m from anything: loc 25, missed 1250, false 0.
    loc, missed, false, n = gospa_parts(np.array([[0.0, 0.0], [500.0, 0.0]]),
                                        np.array([[3.0, 4.0]]), 50.0, 2.0)  # fmt: skip
    assert (loc, missed, false, n) == (25.0, 1250.0, 0.0, 1)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 12), m=st.integers(0, 12))
def test_gospa_equals_stone_soups(seed, n, m):
    ss = pytest.importorskip("stonesoup", reason="Stone Soup (extra 'bench') is not installed")
    del ss
    import datetime

    from stonesoup.metricgenerator.ospametric import GOSPAMetric
    from stonesoup.types.state import State

    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 300, (n, 2))
    y = np.concatenate((x[: m // 2] + rng.normal(0, 20, (min(m // 2, n), 2)),
                        rng.uniform(0, 300, (m - min(m // 2, n), 2))))  # fmt: skip
    now = datetime.datetime(2026, 1, 1)
    truth = [State(np.array([[a], [b]]), timestamp=now) for a, b in x]
    est = [State(np.array([[a], [b]]), timestamp=now) for a, b in y]
    metric = GOSPAMetric(c=50.0, p=2.0)
    if n + m == 0:  # Stone Soup needs at least one state to know the time
        assert gospa(x, y) == 0.0
        return
    single, _ = metric.compute_gospa_metric(est, truth)
    ref = single.value
    loc, missed, false, _ = gospa_parts(x, np.ascontiguousarray(y), 50.0, 2.0)
    assert gospa(x, y) == pytest.approx(ref["distance"], rel=1e-9, abs=1e-9)
    assert loc == pytest.approx(ref["localisation"], rel=1e-9, abs=1e-9)
    assert missed == pytest.approx(ref["missed"], rel=1e-9, abs=1e-9)
    assert false == pytest.approx(ref["false"], rel=1e-9, abs=1e-9)


def test_every_run_has_gospa_and_it_counts_the_misses():
    res = crnsim.simulate(crnsim.Scenario(n_cpi=800), "aoi", seed=3)
    per = res.periods
    parts = per["gospa_localisation"] + per["gospa_missed"] + per["gospa_false"]
    np.testing.assert_allclose(per["gospa"] ** 2, parts, rtol=1e-12)
    assert res.summary()["mean_gospa"] == pytest.approx(per["gospa"].mean())
    # every missed target (no FC track at all) is unassigned, so costs at least c²/2
    assert (per["gospa_missed"] >= 1250.0 * per["n_missed"] - 1e-9).all()


class Fixed:
    """Polls nodes 0–4 forever: looks good on FC-track summaries, bad on GOSPA."""

    def select(self, view, rng):
        return np.arange(view.capacity)


def test_gospa_is_not_fooled_by_a_policy_that_ignores_targets():
    sc = crnsim.Scenario(n_cpi=2000)
    fixed = crnsim.simulate(sc, Fixed(), seed=5).summary()
    aoi = crnsim.simulate(sc, "aoi", seed=5).summary()
    assert fixed["mean_missed"] > 3 * aoi["mean_missed"]
    assert fixed["mean_gospa"] > aoi["mean_gospa"]


def test_cutoff_and_order_are_options():
    sc = crnsim.Scenario(n_cpi=300)
    a = crnsim.simulate(sc, "aoi", seed=1).periods["gospa"]
    b = crnsim.simulate(sc.replace(gospa_cutoff=10.0, gospa_order=1.0), "aoi", seed=1).periods
    assert not np.allclose(a, b["gospa"])
    with pytest.raises(crnsim.ConfigError, match="gospa_order"):
        sc.replace(gospa_order=0.5)


@pytest.mark.parametrize("policy", ["random", "aoi"])
def test_gospa_recomputed_from_the_written_tables_with_scipy(tmp_path, policy):
    """From tracks.parquet (every FC track, false ones too) and truth.parquet alone, scipy's
    assignment gives periods.gospa to 1e-9 in every period (errors.parquet alone does not:
    it leaves out the FC tracks of dead targets)."""
    import pandas as pd
    from scipy.optimize import linear_sum_assignment
    from typer.testing import CliRunner

    from crnsim.cli import app

    out = tmp_path / "run"
    args = ["run", "--policy", policy, "--capacity", "2", "--n-cpi", "600", "--seed", "4"]
    result = CliRunner().invoke(app, [*args, "--trace", "--out", str(out)])
    assert result.exit_code == 0, result.output
    periods = pd.read_parquet(out / "periods.parquet")
    tracks = pd.read_parquet(out / "tracks.parquet")
    truth = pd.read_parquet(out / "truth.parquet")
    errors = pd.read_parquet(out / "errors.parquet")
    assert tracks["false"].any()  # the case that matters is present
    live = tracks[~tracks["false"]].reset_index(drop=True)
    pd.testing.assert_frame_equal(
        live[["t", "track_id", "error", "age", "x", "y"]], errors.reset_index(drop=True)
    )
    c, p = 50.0, 2.0
    by_t = dict(list(tracks.groupby("t")))
    by_cpi = dict(list(truth.groupby("cpi")))
    for row in periods.itertuples():
        y = by_t[row.t][["x", "y"]].to_numpy() if row.t in by_t else np.zeros((0, 2))
        x = by_cpi[row.cpi][["x", "y"]].to_numpy() if row.cpi in by_cpi else np.zeros((0, 2))
        cost = np.minimum(np.linalg.norm(x[:, None, :] - y[None, :, :], axis=2), c) ** p
        i, j = linear_sum_assignment(cost) if cost.size else ([], [])
        total = cost[i, j].sum() + c**p / 2 * abs(len(x) - len(y))
        assert row.gospa == pytest.approx(total ** (1 / p), rel=1e-9, abs=1e-9), row.t
