import numpy as np
import pytest

from crnsim.policies import make_policy
from crnsim.scenario import Scenario
from crnsim.simulation import run_fusion_center, simulate_network, streams
from tests.reference import fusion_center_literal

OPTIONS = [
    {},
    {"fusion": "information"},
    {"fusion": "covariance-intersection", "capacity": 2},
    {"age_unit": "cpi", "between_updates": "predict"},
    {"report_variance": "filter", "capacity": 8},
    {"timeout_unit": "update", "capacity": 3},
    {"initial_scene": "empty", "retire_on_exit": True, "region_size": 300.0},
]


@pytest.mark.parametrize("kw", OPTIONS)
@pytest.mark.parametrize("policy", ["aoi", "ucb", "random"])
def test_engine_equals_literal_algorithm_2(kw, policy):
    sc = Scenario(**{"n_cpi": 400, **kw})
    rng = streams(11)
    truth, history = simulate_network(sc, rng)
    seed_policy = np.random.SeedSequence(5)
    got = run_fusion_center(
        sc, truth, history, make_policy(policy), np.random.default_rng(seed_policy)
    )
    ref = fusion_center_literal(
        sc, truth, history, make_policy(policy), np.random.default_rng(seed_policy)
    )
    assert got.periods["selected"].tolist() == ref["selected"]
    assert got.periods["n_tracks"].tolist() == ref["n_tracks"]
    np.testing.assert_allclose(got.periods["mean_age"], ref["mean_age"])
    err = np.array(ref["errors"])
    np.testing.assert_array_equal(got.errors[["t", "track_id"]].to_numpy(), err[:, :2])
    np.testing.assert_allclose(got.errors["error"], err[:, 2], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.errors["age"], err[:, 3])
    peaks = np.array(ref["peaks"]).reshape(-1, 3)
    np.testing.assert_array_equal(got.peaks.to_numpy(), peaks)


def test_full_feedback_misses_only_unobservable_targets():
    sc = Scenario(n_cpi=800, capacity=15)
    rng = streams(3)
    truth, history = simulate_network(sc, rng)
    res = run_fusion_center(sc, truth, history, make_policy("aoi"), rng["policy"])
    # Every node reports every period, so a live target is missed iff no node can see it.
    np.testing.assert_array_equal(res.periods["n_missed"], res.periods["n_unobservable"])
    assert (res.periods["mean_age"] == 1.0).all()
    assert (res.peaks["peak_age"] == 1.0).all()
