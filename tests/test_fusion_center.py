"""The engine's fusion center against the literal, per-object Algorithm 2 of tests/reference.py,
for every built-in policy and every FC option, and through both drivers (compiled loop and
Python-driven periods)."""

import numpy as np
import pytest

from crnsim.policies import UCB, AoI, Full, InfoGain, Random, RoundRobin
from crnsim.policies.aoi import journal as aoi_journal
from crnsim.scenario import Scenario
from crnsim.simulation import run_fusion_center, simulate_network, streams
from tests.reference import fusion_center_literal

OPTIONS = {
    "paper": {},
    "information": {"fusion": "information"},
    "intersection": {"fusion": "covariance-intersection", "capacity": 2},
    "cpi-predict": {"age_unit": "cpi", "between_updates": "predict"},
    "filter-variance": {"report_variance": "filter", "capacity": 8},
    "update-timeout": {"timeout_unit": "update", "capacity": 3},
    "empty-exit": {"initial_scene": "empty", "retire_on_exit": True, "region_size": 300.0},
    # Coverage that changes as targets move: retired FC tracks are reported again.
    "disk-range": {
        "layout.kind": "uniform",
        "sensing.kind": "disk",
        "sensing.coverage": 0.05,
        "noise.kind": "range",
        "noise.sigma0": 2.0,
        "track_timeout": 8,
    },
    # The journal's rate limit: C_t = 7 or 8 (M δ Δt = 7.5), and 1 or 2 (1.5).
    "rate": {"capacity": "rate:rate=0.5"},
    "rate-small": {"capacity": "rate:rate=0.1", "fusion": "information"},
    # The journal's FC: the report of the node nearest to the position it reports.
    "disk-closest": {
        "layout.kind": "uniform",
        "sensing.kind": "disk",
        "sensing.coverage": 0.3,
        "noise.kind": "range",
        "fusion": "closest",
        "capacity": 8,
    },
}

#: Every built-in policy, method, age and reward; UCB also with a non-default c.
POLICIES = {
    **{
        f"aoi-{m}": (lambda m=m: AoI(method=m))
        for m in ("greedy-matching", "hungarian", "coverage", "coverage-greedy", "additive")
    },
    "aoi-incremented": lambda: AoI(age="incremented"),
    "aoi-coverage-incremented": lambda: AoI(method="coverage", age="incremented"),
    "ucb-sum": lambda: UCB(),
    "ucb-mean-c2": lambda: UCB(c=2.0, reward="mean"),
    "ucb-c0": lambda: UCB(c=0.0),
    "random": Random,
    "info-gain": InfoGain,
    "aoi-whittle": lambda: AoI(index="whittle", method="coverage"),
    "aoi-max-weight": lambda: AoI(index="max-weight", quality=0.5, alpha=0.2),
    "aoi-journal": aoi_journal,
    "round-robin": RoundRobin,
    "full": Full,
}


def python_driven(make):
    """The same policy as a subclass: the engine runs it through the Python driver."""
    pol = make()
    return type(f"Py{type(pol).__name__}", (type(pol),), {})(**_params(pol))


def _params(pol):
    return {k: v for k, v in vars(pol).items() if not k.endswith("_")}


def _check(got, ref):
    assert got.periods["selected"].tolist() == ref["selected"]
    assert got.periods["n_tracks"].tolist() == ref["n_tracks"]
    np.testing.assert_allclose(got.periods["mean_age"], ref["mean_age"])
    err = np.array(ref["errors"]).reshape(-1, 4)
    np.testing.assert_array_equal(got.errors[["t", "track_id"]].to_numpy(), err[:, :2])
    np.testing.assert_allclose(got.errors["error"], err[:, 2], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.errors["age"], err[:, 3])
    peaks = np.array(ref["peaks"]).reshape(-1, 3)
    np.testing.assert_array_equal(got.peaks.to_numpy(), peaks)


def _network(kw, n_cpi=400, seed=11):
    sc = Scenario(**{"n_cpi": n_cpi, **kw})
    truth, history = simulate_network(sc, streams(seed))
    return sc, truth, history


def _run(sc, truth, history, pol):
    if isinstance(pol, Full):
        sc = sc.replace(capacity=f"fixed:c={sc.n_nodes}")
    return sc, run_fusion_center(sc, truth, history, pol, np.random.default_rng(5))


@pytest.mark.parametrize("kw", OPTIONS.values(), ids=OPTIONS.keys())
@pytest.mark.parametrize("policy", ["aoi-greedy-matching", "ucb-sum", "random"])
@pytest.mark.slow
def test_engine_equals_literal_algorithm_2_under_every_option(kw, policy):
    sc, truth, history = _network(kw)
    sc, got = _run(sc, truth, history, POLICIES[policy]())
    ref = fusion_center_literal(sc, truth, history, POLICIES[policy](), np.random.default_rng(5))
    _check(got, ref)


@pytest.mark.parametrize("policy", POLICIES, ids=POLICIES.keys())
@pytest.mark.parametrize("kw", [OPTIONS["paper"], OPTIONS["intersection"]], ids=["paper", "ci"])
@pytest.mark.slow
def test_every_policy_equals_literal_algorithm_2(policy, kw):
    sc, truth, history = _network(kw, n_cpi=300, seed=4)
    sc, got = _run(sc, truth, history, POLICIES[policy]())
    ref = fusion_center_literal(sc, truth, history, POLICIES[policy](), np.random.default_rng(5))
    _check(got, ref)


@pytest.mark.parametrize("policy", POLICIES, ids=POLICIES.keys())
@pytest.mark.parametrize("kw", OPTIONS.values(), ids=OPTIONS.keys())
@pytest.mark.slow
def test_compiled_loop_equals_python_driver(policy, kw):
    """The two drivers run the same steps; this proves it for every policy and option."""
    sc, truth, history = _network(kw, n_cpi=300, seed=7)
    compiled = POLICIES[policy]()
    _, a = _run(sc, truth, history, compiled)
    _, b = _run(sc, truth, history, python_driven(POLICIES[policy]))
    for name in ("periods", "errors", "peaks", "nodes"):
        left, right = getattr(a, name), getattr(b, name)
        assert left.equals(right), (policy, name)
    if isinstance(compiled, UCB):  # the learned state is written back to the object
        assert compiled.counts_.sum() == a.periods["selected"].map(len).sum()


def test_full_feedback_misses_only_unobservable_targets():
    sc = Scenario(n_cpi=800, capacity=15)
    rng = streams(3)
    truth, history = simulate_network(sc, rng)
    res = run_fusion_center(sc, truth, history, AoI(), rng["policy"])
    # Every node reports every period, so a live target is missed iff no node can see it.
    np.testing.assert_array_equal(res.periods["n_missed"], res.periods["n_unobservable"])
    assert (res.periods["mean_age"] == 1.0).all()
    assert (res.peaks["peak_age"] == 1.0).all()
