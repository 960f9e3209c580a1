"""The oracle: the nodes whose reports, fused as the FC fuses them, leave the lowest GOSPA.

The FC's state before each update period is built with the engine's public steps (the
target and node stages, ``fusion_center.apply``); the GOSPA a set of reports would leave is
recomputed here from scratch (the FC's table rules written out with sets, the mean of the
reported positions, GOSPA by ``scipy.optimize.linear_sum_assignment``), never through the
oracle's own trial of ``apply``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import crnsim
from crnsim import ConfigError
from crnsim import fusion_center as fcm
from crnsim.codes import VISIBLE
from crnsim.engine.loop import snapshots
from crnsim.gospa import gospa
from crnsim.nodes import NodeStage
from crnsim.policies import Oracle, check_policy, compiled, oracle, resolve
from crnsim.simulation import streams
from crnsim.targets import simulate_targets


def periods(sc, seed):
    """Each update period of a run before its steps 3–8: (fc, prm, sn, p, apply), where
    ``apply(selected)`` runs the period with that selection (call it once, then go on)."""
    rng = streams(seed)
    truth = simulate_targets(sc, rng["scene"])
    is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
    stage = NodeStage(sc, truth, is_update, rng["noise"])
    n_periods = int(stage.update_cpis.size)
    fc = fcm.new_state(sc.n_nodes, truth.n_targets)
    prm = fcm.fc_params(sc)
    rec = fcm.new_record(n_periods, sc.n_selected, sc.n_nodes, 1 << 16)
    setting = compiled.Setting(sc, stage.tracks.size, truth)
    for block in stage:
        width = np.full(block.update_cpis.size, sc.n_selected, dtype=np.intp)
        sn = snapshots(block, stage.tracks, width)
        rep = fcm.new_reports(max(int(np.diff(block.snapshot_offsets).max(initial=0)), 1))
        for p in range(block.update_cpis.size):
            i = block.first_period + p

            def apply(selected, p=p, i=i, sn=sn, rep=rep):
                sel = np.asarray(selected, dtype=np.intp)
                fcm.apply(fc, prm, sn, p, i, sel, rec, rep)

            yield truth, setting, fc, prm, sn, p, apply


def truth_at(truth, cpi):
    ids = np.flatnonzero((truth.first <= cpi) & (truth.last >= cpi))
    return truth.position[truth.rows_start[ids] + cpi - truth.first[ids]]


def reference_gospa(x, y, c, order):
    """GOSPA (α = 2) by a full assignment with cost min(d, c)^p."""
    if len(x) == 0 or len(y) == 0:
        return (c**order / 2 * (len(x) + len(y))) ** (1 / order)
    d = np.linalg.norm(x[:, None, :] - y[None, :, :], axis=2)
    cost = np.minimum(d, c) ** order
    rows, cols = linear_sum_assignment(cost)
    total = cost[rows, cols].sum() + c**order / 2 * abs(len(x) - len(y))
    return float(total ** (1 / order))


def after_fusion(fc, sn, p, subset):
    """The FC's track positions right after period ``p`` with the reports of ``subset``,
    under mean fusion and held estimates, from the table rules of docs/model.md."""
    subset = set(int(k) for k in subset)
    active = [int(j) for j in fc.ids[: fc.counters[0]]]
    rows = np.arange(sn.offsets[p], sn.offsets[p + 1])
    node = sn.node_of[sn.track[rows]]
    target = sn.target_of[sn.track[rows]]
    held = {(int(k), int(j)) for k, j in zip(node, target, strict=True) if k in subset}
    retired = {
        j for j in active
        if any(fc.visibility[j, k] == VISIBLE and (k, j) not in held for k in subset)
    }  # fmt: skip
    closed = set(np.flatnonzero(fc.closed).tolist()) | retired
    estimate = {j: fc.state[j, :2].copy() for j in active if j not in retired}
    for j in {j for _, j in held} - closed:
        mine = [r for r in range(rows.size) if target[r] == j and node[r] in subset]
        estimate[j] = sn.state[rows[mine], :2].mean(axis=0)
    return np.array(list(estimate.values()), dtype=float).reshape(-1, 2)


def scores(sc, truth, fc, sn, p, subsets):
    x = truth_at(truth, int(sn.cpis[p]))
    return [
        reference_gospa(x, after_fusion(fc, sn, p, s), sc.gospa_cutoff, sc.gospa_order)
        for s in subsets
    ]


def oracle_choice(policy, setting, fc, prm, sn, p):
    state = policy.kernels(setting).state
    out = np.empty(setting.scenario.n_selected, dtype=np.intp)
    oracle.choose(state, fc, prm, sn, p, out)
    return out


SMALL = [(4, 2, 0), (5, 2, 1), (5, 3, 2), (6, 3, 3), (6, 1, 4), (6, 2, 5)]


@pytest.mark.parametrize(("m", "c", "seed"), SMALL)
def test_exact_mode_reaches_the_minimum_of_an_exhaustive_search(m, c, seed):
    sc = crnsim.Scenario(n_nodes=m, capacity=c, n_cpi=160, observe_prob=0.5)
    exact, greedy = Oracle(exact_max=10**6), Oracle(exact_max=0)
    subsets = list(itertools.combinations(range(m), c))
    gaps = []
    for truth, setting, fc, prm, sn, p, apply in periods(sc, seed):
        best = scores(sc, truth, fc, sn, p, subsets)
        chosen = oracle_choice(exact, setting, fc, prm, sn, p)
        greedy_chosen = oracle_choice(greedy, setting, fc, prm, sn, p)
        got, got_greedy = scores(sc, truth, fc, sn, p, [chosen, greedy_chosen])
        assert got == pytest.approx(min(best), rel=1e-9, abs=1e-9)
        assert got_greedy >= min(best) - 1e-9  # greedy is never better than exact
        if c == 1:
            assert got_greedy == pytest.approx(got, rel=1e-9, abs=1e-9)
        gaps.append(got_greedy - got)
        apply(chosen)
    assert len(gaps) > 20
    if c > 1:  # the search is exhaustive indeed: greedy loses somewhere
        assert max(gaps) > 1e-6


OPTIONS = [
    {},
    {"fusion": "information"},
    {"fusion": "covariance-intersection"},
    {"between_updates": "predict"},
    {"age_unit": "cpi", "report_variance": "filter"},
    {"initial_scene": "empty", "retire_on_exit": True},
]


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: ",".join(o) or "paper")
@pytest.mark.parametrize("exact_max", [0, 10**6])
def test_the_gospa_the_oracle_aims_at_is_the_one_the_run_records(options, exact_max):
    """Its trial of a period (the FC's own steps on a copy) is that period as the FC then
    runs it: the GOSPA of its choice is the one ``simulate`` records, under every fusion
    rule and FC option; and ``simulate`` selects what ``choose`` does."""
    sc = crnsim.Scenario(n_nodes=7, capacity=2, n_cpi=200, **options)
    policy = Oracle(exact_max=exact_max)
    assert policy.is_exact(sc) == (exact_max > 0)
    run = crnsim.simulate(sc, policy, seed=3)
    aimed, picked = [], []
    for truth, setting, fc, prm, sn, p, apply in periods(sc, 3):
        state = policy.kernels(setting).state
        out = np.empty(sc.n_selected, dtype=np.intp)
        oracle.choose(state, fc, prm, sn, p, out)
        aimed.append(oracle.cost_after(state, fc, prm, sn, p, out) ** (1 / sc.gospa_order))
        picked.append(out.tolist())
        apply(out)
        after = fc.state[fc.ids[: fc.counters[0]], :2]
        assert aimed[-1] == pytest.approx(
            gospa(truth_at(truth, int(sn.cpis[p])), after, sc.gospa_cutoff, sc.gospa_order),
            rel=1e-9, abs=1e-9,
        )  # fmt: skip
    assert picked == [list(s) for s in run.periods["selected"]]
    np.testing.assert_allclose(aimed, run.periods["gospa"], rtol=1e-9, atol=1e-9)


def test_greedy_equals_exact_for_one_node_per_period():
    sc = crnsim.Scenario(n_nodes=8, capacity=1, n_cpi=600)
    greedy = crnsim.simulate(sc, "oracle:exact_max=0", seed=1)
    exact = crnsim.simulate(sc, "oracle", seed=1)
    assert Oracle().is_exact(sc) and not Oracle(exact_max=0).is_exact(sc)
    assert greedy.periods.equals(exact.periods)


def test_over_a_default_run_it_beats_the_best_feasible_policies_on_gospa():
    """Default scenario (C = 5 of 15), greedy (the cheap mode) and exact: below `aoi`,
    `aoi-journal` and `info-gain` on two seeds (docs/policies.md has every policy)."""
    sc = crnsim.Scenario()
    for seed in (0, 1):
        mean = {
            spec: crnsim.simulate(sc, spec, seed=seed).summary()["mean_gospa"]
            for spec in ("oracle:exact_max=0", "aoi", "aoi-journal", "info-gain")
        }
        oracle_gospa = mean.pop("oracle:exact_max=0")
        assert oracle_gospa < min(mean.values()), (seed, oracle_gospa, mean)


@pytest.mark.parametrize("value", [-1, 10**9 + 1, 2.5, True, "many", math.inf])
def test_a_bad_exact_max_is_one_line_naming_it(value):
    with pytest.raises(ConfigError, match="'exact_max'") as err:
        resolve(f"oracle:exact_max={value!r}")
    assert "\n" not in str(err.value)


def test_options_name_and_engine_only():
    policy = resolve("oracle:EXACT_MAX=7")
    assert policy.exact_max == 7 and policy.name == "oracle:exact_max=7"
    assert resolve("oracle").name == "oracle" and Oracle.uses_ground_truth
    assert policy.select is None and compiled.runs_compiled(policy)
    check_policy(Oracle(exact_max=0))
    check_policy(Oracle())
    with pytest.raises(ConfigError, match="needs the truth"):
        Oracle().kernels(compiled.Setting(crnsim.Scenario(), 0))


def test_exact_mode_searches_the_c_t_subsets_of_a_period_below_the_width():
    """A rate capacity: a period's C_t may be below the width the state was made for. The
    exhaustive search must try C_t-subsets only (its scratch holds the width's entries from
    a larger period before: they must not enter)."""
    m = 6
    sc = crnsim.Scenario(n_nodes=m, capacity=3, n_cpi=160, observe_prob=0.5)
    exact = Oracle(exact_max=10**6)
    state, checked = None, 0
    for truth, setting, fc, prm, sn, p, apply in periods(sc, 7):
        if state is None:
            state = exact.kernels(setting).state
        wide = np.empty(3, dtype=np.intp)
        oracle.choose(state, fc, prm, sn, p, wide)  # fills the scratch with 3 entries
        out = np.empty(2, dtype=np.intp)
        oracle.choose(state, fc, prm, sn, p, out)
        best = min(scores(sc, truth, fc, sn, p, list(itertools.combinations(range(m), 2))))
        (got,) = scores(sc, truth, fc, sn, p, [out])
        assert got == pytest.approx(best, rel=1e-9, abs=1e-9)
        checked += 1
        apply(wide)
    assert checked > 20


def test_the_oracle_is_exact_only_if_every_c_t_is_enumerable():
    sc = crnsim.Scenario(n_nodes=18, dt=1.0, capacity="rate:rate=0.6389")  # 11.5: C_t 11, 12
    assert sorted({11, 12}) == compiled.possible_capacities(sc)
    assert Oracle(exact_max=20_000).is_exact(sc) is False  # C(18, 11) = 31,824
    assert Oracle(exact_max=40_000).is_exact(sc) is True
