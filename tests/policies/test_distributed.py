"""Distributed updating (dist-random, aoii): budgets, loads, options; the engine-only
policies (these and the oracle, whose own tests are test_oracle.py)."""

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


@pytest.mark.parametrize("capacity", [2, 5, 10])
def test_aoii_keeps_the_budget_from_the_first_period(capacity):
    """Its level is set from the budget before the run: over a default-length run the mean
    load is within 5% of C for every seed tested, already in the run's first fifth; no node
    pushes more than 5% over δ (a node whose estimates agree with the FC's spends less)."""
    sc = crnsim.Scenario(capacity=capacity)
    delta = capacity / 15
    for seed in range(3):
        res = crnsim.simulate(sc, "aoii", seed=seed)
        load = res.periods["load"]
        assert abs(load.mean() / capacity - 1) < 0.05, (seed, load.mean())
        assert abs(load.iloc[: len(load) // 5].mean() / capacity - 1) < 0.1, seed
        assert res.nodes["push_rate"].max() < 1.05 * delta, seed
        assert load.std() > 0  # the FC takes every push: the load varies


@pytest.mark.parametrize("spec", ["aoii:overflow=cap", "dist-random:overflow=cap"])
def test_cap_spends_the_budget_in_every_period(spec):
    """Under cap the FC takes C pushes at most and polls the shortfall at random: the load
    is C in every period (it was 1.49 of 2 for dist-random when the shortfall was lost)."""
    res = crnsim.simulate(crnsim.Scenario(capacity=2), spec, seed=2)
    assert (res.periods["load"] == 2).all()


def test_the_dither_decides_at_the_level():
    """A node with no history pushes iff max_j s_kj ≥ 1 and its U reaches λ = 1 − δ: so
    with δ = 0.2 the push rate is δ from the first period."""
    from crnsim.policies.distributed import aoii_into, new_state

    state = new_state(4, 0.2)
    out = np.empty(4, dtype=np.intp)
    n = aoii_into(np.array([1.0, 1.0, 3.0, 0.0]), state, np.array([0.9, 0.1, 0.85, 0.99]), out)
    assert out[:n].tolist() == [0, 2]  # node 1's U is below 0.8, node 3 is never wrong
    rng = np.random.default_rng(0)
    pushes = 0
    for _ in range(4000):
        pushes += aoii_into(np.ones(1), new_state(1, 0.2), rng.random(1), out)
    assert abs(pushes / 4000 - 0.2) < 0.03


def test_cap_keeps_the_pushers_of_the_smallest_uniforms_and_fills_the_shortfall():
    from crnsim.policies.distributed import cap_into

    out = np.array([0, 1, 3, 4, -1, -1], dtype=np.intp)  # 4 pushed
    u = np.array([0.9, 0.8, 0.0, 0.1, 0.2, 0.05])
    assert cap_into(out, 4, 2, u) == 2 and out[:2].tolist() == [3, 4]  # not the lowest index
    out = np.array([0, 4, -1, -1, -1, -1], dtype=np.intp)  # 2 pushed, C = 4
    assert cap_into(out, 2, 4, u) == 4 and out[:4].tolist() == [0, 2, 4, 5]
    kept = np.zeros(6)
    rng = np.random.default_rng(1)
    for _ in range(3000):  # each of 4 pushers is kept with chance 2/4
        out = np.array([0, 1, 3, 4, -1, -1], dtype=np.intp)
        n = cap_into(out, 4, 2, rng.random(6))
        kept[out[:n]] += 1
    assert np.all(np.abs(kept[[0, 1, 3, 4]] / 3000 - 0.5) < 0.05) and kept[[2, 5]].sum() == 0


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
    with pytest.raises(ConfigError, match=r"overrides observe of a compiled policy"):
        crnsim.simulate(sc, sub, seed=0)
