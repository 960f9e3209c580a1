"""Distributed updating (dist-random, aoii) and the oracle: budgets, loads, options."""

import numpy as np
import pytest

import crnsim
from crnsim.errors import ConfigError
from crnsim.policies import AoII, DistRandom, Oracle, compiled, resolve


def test_dist_random_push_rates_are_the_budget():
    # Each node pushes Bernoulli(δ = 5/15) per period: over U periods a rate's sd is
    # √(δ(1−δ)/U); 5 sd cannot flake (15 nodes) and still catches a wrong δ.
    res = crnsim.simulate(crnsim.Scenario(n_cpi=8000), "dist-random", seed=3)
    u = len(res.periods)
    delta = 5 / 15
    sd = np.sqrt(delta * (1 - delta) / u)
    assert np.all(np.abs(res.nodes["push_rate"] - delta) < 5 * sd)
    load = res.periods["load"]
    assert abs(load.mean() - 5.0) < 5 * np.sqrt(15 * delta * (1 - delta) / u)
    assert (res.periods["selected"].map(len) == load).all()


def test_aoii_keeps_the_budget_in_the_long_run():
    """θ climbs from 1 at most η(1 − δ) per period, so the start is over budget (stated in
    docs/policies.md); once θ has adapted, each node's push rate is δ up to its noise."""
    res = crnsim.simulate(crnsim.Scenario(n_cpi=40_000), "aoii", seed=1)
    per = res.periods
    late = per.iloc[len(per) // 2 :]
    delta = 5 / 15
    picked = np.zeros(15)
    for row in late["selected"]:
        picked[row] += 1
    rate = picked / len(late)
    assert np.all(rate < delta + 0.05), rate
    assert late["load"].mean() <= 5.0 + 0.25
    early = per.iloc[: len(per) // 20]
    assert early["load"].mean() > 5.0  # the transient the docs state


@pytest.mark.parametrize("spec", ["aoii:overflow=cap", "dist-random:overflow=cap"])
def test_cap_never_exceeds_the_capacity(spec):
    res = crnsim.simulate(crnsim.Scenario(n_cpi=2000), spec, seed=2)
    assert res.periods["load"].max() <= 5
    assert res.periods["load"].mean() <= 5


@pytest.mark.parametrize(
    "spec, needle",
    [("aoii:overflow=drop", "drop"), ("aoii:eta=0", "eta"), ("dist-random:eta=1", "eta")],
)
def test_bad_distributed_options(spec, needle):
    with pytest.raises(ConfigError, match=needle):
        resolve(spec)


@pytest.mark.parametrize("policy", [AoII(), DistRandom(), Oracle()])
def test_engine_only_policies_have_kernels_and_no_view_select(policy):
    assert policy.select is None and compiled.runs_compiled(policy)


def test_a_subclass_of_a_distributed_policy_runs_compiled_unless_it_overrides_a_hook():
    sc = crnsim.Scenario(n_cpi=120)
    same = type("Mine", (AoII,), {})()
    assert crnsim.simulate(sc, same, seed=0).periods.equals(
        crnsim.simulate(sc, AoII(), seed=0).periods
    )
    sub = type("Mine", (AoII,), {"observe": lambda self, reports: None})()
    with pytest.raises(ConfigError, match=r"has no select.*and no compiled kernels"):
        crnsim.simulate(sc, sub, seed=0)


def test_the_oracle_uses_ground_truth_and_beats_feasible_policies_on_error():
    sc = crnsim.Scenario(n_cpi=2000)
    oracle = crnsim.simulate(sc, "oracle", seed=6).summary()
    aoi = crnsim.simulate(sc, "aoi", seed=6).summary()
    assert Oracle.uses_ground_truth
    assert oracle["mean_error"] < aoi["mean_error"]
