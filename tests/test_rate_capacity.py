"""The journal's rate limit (``capacity.kind = "rate"``): every node may report δ times per
second, so the FC takes C_t = ⌊M δ Δt⌋ + Bernoulli(frac(M δ Δt)) reports in update period t.

The engine against its definition: C_t from the capacity's own stream (the same for every
policy of a seed), exactly C_t nodes in every period for every central policy, compiled
and Python drivers alike; its law, measured; what it cannot run yet, refused in one line.
(tests/test_fusion_center.py runs it against the literal Algorithm 2.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.experiments.suite import _budget
from crnsim.policies import available, resolve
from tests.digests import as_python_policy

RATE = {"capacity": "rate:rate=0.3", "dt": 0.2, "update_prob": 1.0, "n_nodes": 20}
CENTRAL = [p for p in available() if p not in {"dist-random", "aoii", "full"}]


def test_the_law_of_c_t():
    comp = Scenario(**RATE).components.capacity
    x = 20 * 0.3 * 0.2  # 1.2: one report, and a second with probability 0.2
    c = comp.per_period(np.random.default_rng(3), 200_000, 20, 0.2)
    assert set(np.unique(c).tolist()) == {1, 2}
    assert abs(c.mean() - x) < 4 * math.sqrt(0.2 * 0.8 / c.size)
    # Whole numbers need no draw; the cap is M.
    whole = comp.model_copy(update={"rate": 0.5}).per_period(np.random.default_rng(0), 50, 20, 0.2)
    assert (whole == 2).all()
    over = comp.model_copy(update={"rate": 10.0}).per_period(np.random.default_rng(0), 50, 20, 1.0)
    assert (over == 20).all()
    assert comp.peak(20, 0.2) == 2 and comp.budget(20, 0.2) == pytest.approx(x)
    assert Scenario(**RATE).capacity == 2 and Scenario(**RATE).n_selected == 2


def test_every_central_policy_takes_exactly_c_t_and_the_same_c_t():
    sc = Scenario(n_cpi=300, **RATE)
    loads = {}
    for spec in CENTRAL:
        res = crnsim.simulate(sc, spec, seed=4)
        sel = res.periods["selected"]
        assert all(len(set(s)) == len(s) for s in sel), spec
        loads[spec] = sel.map(len).tolist()
    first = loads[CENTRAL[0]]
    assert all(v == first for v in loads.values())  # common random numbers
    assert set(first) == {1, 2} and 0.1 < np.mean(first) - 1 < 0.35
    # the stream: a child of the policy stream's seed, whatever the policy
    seeds = crnsim.simulation.stream_seeds(4)
    seq = seeds["policy"]
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, (1 << 40) + 5))
    u = np.random.default_rng(child).random(len(first))
    assert first == (1 + (u < 1.2 - 1)).tolist()


@pytest.mark.parametrize("spec", ["aoi", "random", "ucb", "info-gain", "aoi:coverage"])
def test_the_python_driver_takes_c_t_too(spec):
    sc = Scenario(n_cpi=250, **{**RATE, "capacity": "rate:rate=0.9"})  # C_t 3 or 4
    compiled = crnsim.simulate(sc, spec, seed=2)
    python = crnsim.simulate(sc, as_python_policy(resolve(spec)), seed=2)
    for name in ("periods", "errors", "peaks", "nodes"):
        assert getattr(compiled, name).equals(getattr(python, name)), name
    assert set(compiled.periods["selected"].map(len)) == {3, 4}


def test_a_wrong_count_from_a_python_policy_is_one_line():
    class Two(crnsim.policies.BasePolicy):
        name = "two"

        def select(self, view, rng):
            return np.arange(2)

    sc = Scenario(n_cpi=100, **RATE)  # C_t is 1 in most periods
    with pytest.raises(crnsim.errors.PolicyError, match="returned 2 nodes, expected capacity 1"):
        crnsim.simulate(sc, Two(), seed=0)


def test_what_it_cannot_run_yet_is_refused_and_full_polls_every_node():
    sc = Scenario(n_cpi=80, **RATE)
    for spec in ("dist-random", "aoii"):
        with pytest.raises(ConfigError, match=rf"^policy '{spec}' is distributed: .*fixed"):
            crnsim.simulate(sc, spec, seed=0)
    full = crnsim.simulate(sc, "full", seed=0)
    assert (full.periods["selected"].map(len) == 20).all()
    assert _budget(sc) == pytest.approx(1.2) and _budget(Scenario()) == 5


def test_the_paper_is_unchanged_by_the_capacity_family():
    plain = crnsim.simulate(Scenario(n_cpi=200), "aoi", seed=1)
    fixed = crnsim.simulate(Scenario(n_cpi=200, capacity="fixed:c=5"), "aoi", seed=1)
    assert plain.periods.equals(fixed.periods)


def test_the_journal_preset_puts_the_journal_network_together():
    from typer.testing import CliRunner

    from crnsim.cli import app
    from crnsim.presets import SUITE

    sc = Scenario.preset("journal")
    comps = sc.components
    assert (sc.n_nodes, sc.dt, sc.update_prob) == (20, 0.2, 1.0)
    assert [comps.get(f).kind for f in ("targets", "layout", "sensing", "noise", "capacity")] == [
        "journal", "uniform", "disk", "range", "rate"
    ]  # fmt: skip
    assert comps.fusion.kind == "closest" and comps.sensing.coverage == 0.1
    assert comps.noise.sigma0 == 0.01 and comps.capacity.rate == 0.25
    assert sc.capacity == 1 and _budget(sc) == pytest.approx(1.0)
    assert "journal" not in SUITE  # not in compare's standard suite
    args = ["run", "--preset", "journal", "--policy", "aoi-journal:weight=range", "--n-cpi", "60"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "components: targets journal" in res.output and "C = 1" in res.output


def test_coverage_runs_compiled_only_if_every_c_t_is_enumerable():
    from crnsim.policies import AoI
    from crnsim.policies.compiled import Setting

    on = Scenario(n_nodes=18, capacity="rate:rate=0.6389")  # 11.5: C(18, 11) = 31,824
    assert AoI(method="coverage").kernels(Setting(on, 0)) is None  # the Python driver
    fixed = Scenario(n_nodes=18, capacity=12)  # C(18, 12) = 18,564: enumerable
    assert AoI(method="coverage").kernels(Setting(fixed, 0)) is not None
    # a whole M δ Δt to 1e-9 has one C_t and a peak of it (7.000000000000001 is 7)
    sc = Scenario(n_nodes=25, capacity="rate:rate=0.28")
    assert sc.capacity == 7 and sc.components.capacity.possible(25, 1.0) == [7]


def test_compare_takes_a_scenario_file_with_a_rate_and_a_disk(tmp_path):
    """Columns of options that only some points' kinds have are None elsewhere (it failed
    after every simulation had run); the budget of a rate is M δ Δt, a float."""
    from crnsim.experiments.compare import run_compare

    rate = tmp_path / "rate.toml"
    rate.write_text('dt = 0.2\nupdate_prob = 1.0\nn_nodes = 20\n[capacity]\nkind = "rate"\n'
                    "rate = 0.3\n")  # fmt: skip
    disk = tmp_path / "disk.toml"
    disk.write_text('[layout]\nkind = "uniform"\n[sensing]\nkind = "disk"\ncoverage = 0.2\n')
    res = run_compare(
        tmp_path / "out", policies=["random"], scenarios=["paper"],
        scenario_files=[rate, disk], runs=2, quick=True, workers=1, progress=False,
    )  # fmt: skip
    runs = res["runs"]
    by = runs.groupby("scenario")
    assert by["budget"].first().to_dict() == {"paper": 5.0, "rate": pytest.approx(1.2), "disk": 5.0}
    assert runs.loc[runs["scenario"] == "rate", "capacity.rate"].eq(0.3).all()
    assert runs.loc[runs["scenario"] == "paper", "capacity.rate"].isna().all()
    assert runs.loc[runs["scenario"] == "disk", "sensing.coverage"].eq(0.2).all()
