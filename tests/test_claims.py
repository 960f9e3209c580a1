"""Verdicts of the Results claims on synthetic tables, and their flips when the data flips.

``make_data`` builds a small, paper-like set of tables (also used by the figure and report
tests): exponential ECDFs with ±1 pp bands, flat age curves, a start-up spike of missed
tracks, and per-run summaries with a little noise.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crnsim.paper import rules as cl
from crnsim.paper.claims import COLUMNS, VERDICTS, evaluate_claims

N_NODES, MEAN_TARGETS, P_O = 15, 20.0, 0.2
FLOOR = MEAN_TARGETS * (1 - P_O) ** N_NODES
THRESHOLDS = np.linspace(0.0, 30.0, 61)
HALF_CI = 0.01
CAPS = (15, 10, 5, 2)


def ecdf(scale: float, *, lost: float = 0.0, lost_scale: float = 30.0) -> np.ndarray:
    """1 − exp(−θ/scale), a fraction ``lost`` of tracks with the larger ``lost_scale``."""
    good = 1.0 - np.exp(-THRESHOLDS / scale)
    bad = 1.0 - np.exp(-THRESHOLDS / lost_scale)
    return (1.0 - lost) * good + lost * bad


def ecdf_table(col: str, curves: dict[object, np.ndarray]) -> pd.DataFrame:
    parts = []
    for key, f in curves.items():
        parts.append(
            pd.DataFrame(
                {
                    col: key,
                    "threshold": THRESHOLDS,
                    "fraction": f,
                    "ci_low": np.clip(f - HALF_CI, 0, 1),
                    "ci_high": np.clip(f + HALF_CI, 0, 1),
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def fig1_table(*, flags: bool = True) -> pd.DataFrame:
    """Straight flight, a turn shown at CPI 40, retirement after CPI 79, rows up to 85."""
    rng = np.random.default_rng(0)
    cpi = np.arange(86)
    v1, v2 = np.array([3.0, 1.0]), np.array([-1.0, 2.5])
    pos = np.zeros((86, 2))
    pos[0] = (100.0, 200.0)
    for n in range(1, 86):
        pos[n] = pos[n - 1] + (v1 if n < 40 else v2)
    true = pos.copy()
    true[80:] = np.nan
    est = pos + rng.normal(0, 0.3, pos.shape)
    est[83:] = np.nan
    flag = np.zeros(86, bool)
    if flags:
        flag[[0, 1, 41, 42, 82]] = True
    df = pd.DataFrame(
        {
            "cpi": cpi,
            "x_true": true[:, 0],
            "y_true": true[:, 1],
            "x_est": est[:, 0],
            "y_est": est[:, 1],
            "flag": flag,
        }
    )
    df.attrs.update(target_id=7, node=3, variance=0.25)
    return df


AGE = {15: 1.0, 10: 1.2, 5: 3.5, 2: 8.0}
MISSED = {15: 0.75, 10: 1.5, 5: 4.0, 2: 9.0}
PEAK = {"aoi": 3.0, "ucb": 5.0, "random": 6.0}


def make_data(
    *,
    age: dict[int, float] | None = None,
    missed: dict[int, float] | None = None,
    peak: dict[str, float] | None = None,
    cap_scales: dict[int, float] | None = None,
    aoi_scale: float = 3.5,
    random_scale: float = 5.0,
    ucb: np.ndarray | None = None,
    aoi: np.ndarray | None = None,
    spike: float = 15.0,
    n_periods: int = 200,
    reports: float = 7.6,
    unobservable: float = FLOOR,
    turns_flagged: float = 1.0,
    retire_delay: int = 3,
) -> dict[str, pd.DataFrame]:
    age = age or AGE
    missed = missed or MISSED
    peak = peak or PEAK
    cap_scales = cap_scales or {15: 3.0, 10: 3.1, 5: 6.0, 2: 10.0}
    rng = np.random.default_rng(1)
    t = np.arange(1, n_periods + 1)
    fig5 = pd.concat(
        [pd.DataFrame({"capacity": c, "t": t, "mean_age": age[c]}) for c in CAPS],
        ignore_index=True,
    )
    live = 20.0 + np.sin(t / 10.0)
    fig6 = pd.concat(
        [
            pd.DataFrame(
                {
                    "capacity": c,
                    "t": t,
                    "n_targets": live,
                    "n_missed": missed[c] + spike * np.exp(-(t - 1) / 3.0),
                    "unobservable": FLOOR,
                }
            )
            for c in CAPS
        ],
        ignore_index=True,
    )
    fig4 = pd.DataFrame(
        {
            "policy": list(peak),
            "mean_peak_age": list(peak.values()),
            "ci_low": [v * 0.95 for v in peak.values()],
            "ci_high": [v * 1.05 for v in peak.values()],
        }
    )
    rows = []
    for c in CAPS:
        for run in range(10):
            rows.append(
                {
                    "policy": "aoi",
                    "capacity": c,
                    "run": run,
                    "seed": 100 + run,
                    "mean_error": 3.0,
                    "frac_under_5m": 0.7,
                    "mean_age": age[c] + rng.normal(0, 0.02),
                    "mean_peak_age": 2 * age[c],
                    "mean_missed": missed[c] + rng.normal(0, 0.02),
                }
            )
    for p in ("ucb", "random"):
        for run in range(10):
            rows.append(
                {
                    "policy": p,
                    "capacity": 5,
                    "run": run,
                    "seed": 100 + run,
                    "mean_error": 4.0,
                    "frac_under_5m": 0.6,
                    "mean_age": 5.0,
                    "mean_peak_age": peak[p],
                    "mean_missed": 6.0,
                }
            )
    ucb_curve = ecdf(3.0, lost=0.2) if ucb is None else ucb
    counts = pd.DataFrame(
        [
            {
                "policy": pol,
                "capacity": cap,
                "run": run,
                "mean_reports": reports + 1.5,
                "mean_heard": reports + 0.1 * ((run % 3) - 1),
                "max_heard": int(reports) + 6,
                "max_reports": int(reports) + 6,
                "mean_unobservable": unobservable + 0.05 * ((run % 3) - 1),
            }
            for pol, cap in (("aoi", 5), ("ucb", 5), ("random", 5), ("aoi", 2))
            for run in range(10)
        ]
    )
    return {
        "fig1_single_track": fig1_table(),
        "fig2_capacity_ecdf": ecdf_table("capacity", {c: ecdf(s) for c, s in cap_scales.items()}),
        "fig3_policy_ecdf": ecdf_table(
            "policy",
            {
                "aoi": ecdf(aoi_scale) if aoi is None else aoi,
                "ucb": ucb_curve,
                "random": ecdf(random_scale),
            },
        ),
        "fig4_peak_age": fig4,
        "fig5_mean_age": fig5,
        "fig6_targets": fig6,
        "runs": pd.DataFrame(rows),
        "period_counts": counts,
        "turn_flags": pd.DataFrame(
            {
                "target_id": np.arange(20),
                "node": 0,
                "cpi": 10,
                "dv": 6.0,
                "big": True,
                "flagged": np.arange(20) < round(20 * turns_flagged),
            }
        ),
        "retirements": pd.DataFrame(
            {
                "node": 0,
                "target_id": np.arange(8),
                "last_cpi": 50,
                "dropped": 50 + retire_delay,
                "delay": retire_delay,
            }
        ),
    }


def evaluate(data: dict[str, pd.DataFrame], **kw: object) -> pd.DataFrame:
    return evaluate_claims(data, N_NODES, MEAN_TARGETS, P_O, **kw)  # type: ignore[arg-type]


def verdict(table: pd.DataFrame, words: str) -> str:
    hit = table[table["claim"].str.contains(words, regex=False)]
    assert len(hit) == 1, f"{words!r} matches {len(hit)} claims"
    return str(hit["verdict"].iloc[0])


VERY_SLIGHT = "very slightly reduced"
MUCH = "much worse"
TWO = "further to 2 nodes"
EIGHT = "= 8 targets"
TWENTY = "20 radar nodes"
GAIN = "10% - 15% more"
UCB_HIGH = "high error cases"
BEST = "perform the best"
WORST = "worst performance"
PEAK_AOI = "terms of peak age"
PEAK_UCB = "better than random selection (peak age)"
AGE_DEC = "lower mean age"
NEAR_ONE = "near one"
SEVERAL = "several time steps"
MISSED_DEC = "inversely correlated"
SPIKE = "spikes"
FLOOR_LT1 = "<1 unobservable"
ACCURATE = "accurate track"
TURN = "changes velocity"
OBS_TURNS = "part 1 of 2: turns"
RETIRE = "part 2 of 2: retires"
FULL_SOME = "part 1 of 2: some missed"
FULL = "part 2 of 2: as many as the unobservable"


def test_table_shape_and_verdict_values():
    table = evaluate(make_data())
    assert list(table.columns) == list(COLUMNS)
    assert set(table["verdict"]) <= set(VERDICTS)
    assert table["measured"].str.len().min() > 10
    assert set(table["figure"]) == {f"Fig. {i}" for i in range(1, 7)}


def test_paper_like_data_supports_the_claims():
    table = evaluate(make_data(), empty_start=True)
    expected = {
        ACCURATE: "holds",
        TURN: "holds",
        OBS_TURNS: "holds",
        RETIRE: "holds",
        VERY_SLIGHT: "holds",
        MUCH: "holds",
        TWO: "holds",
        EIGHT: "holds",
        TWENTY: "not tested",
        GAIN: "holds",
        UCB_HIGH: "holds",
        BEST: "holds",
        PEAK_AOI: "holds",
        PEAK_UCB: "holds",
        AGE_DEC: "holds",
        NEAR_ONE: "holds",
        SEVERAL: "holds",
        MISSED_DEC: "holds",
        SPIKE: "holds",
        FLOOR_LT1: "holds",
        FULL_SOME: "holds",
        FULL: "holds",
    }
    got = {k: verdict(table, k) for k in expected}
    assert got == expected
    # Random is worst against AoI, but UCB falls below it in the tail: only partly.
    assert verdict(table, WORST) == "partly"


def test_aoi_worse_than_random_flips_the_tracking_claims():
    # AoI below random and below UCB at every threshold.
    table = evaluate(make_data(aoi=ecdf(8.0, lost=0.3)))
    assert verdict(table, GAIN) == "does not hold"
    assert verdict(table, BEST) == "does not hold"
    # Below random, but significantly above UCB in the tail: only partly the best.
    table = evaluate(make_data(aoi_scale=8.0))
    assert verdict(table, GAIN) == "does not hold"
    assert verdict(table, BEST) == "partly"


def test_aoi_gain_outside_10_to_15_pp_is_partly():
    # AoI far better than random: a gap of ~30 pp, significant but not "10–15%".
    assert verdict(evaluate(make_data(aoi_scale=1.5, random_scale=8.0)), GAIN) == "partly"


def test_ucb_better_than_random_in_the_tail_does_not_hold():
    table = evaluate(make_data(ucb=ecdf(4.0)))
    assert verdict(table, UCB_HIGH) == "does not hold"


def test_capacity_claims_flip():
    far = evaluate(make_data(cap_scales={15: 3.0, 10: 6.0, 5: 6.5, 2: 10.0}))
    assert verdict(far, VERY_SLIGHT) == "does not hold"
    close = evaluate(make_data(cap_scales={15: 3.0, 10: 3.0, 5: 3.0, 2: 10.0}))
    assert verdict(close, MUCH) == "does not hold"
    inverted = evaluate(make_data(cap_scales={15: 3.0, 10: 3.1, 5: 10.0, 2: 6.0}))
    assert verdict(inverted, TWO) == "does not hold"


def test_slight_but_not_very_slight_is_partly():
    # exp(−θ/3.0) − exp(−θ/3.8) peaks near 8 pp: under 10, over 5.
    assert verdict(evaluate(make_data(cap_scales={15: 3.0, 10: 3.8})), VERY_SLIGHT) == "partly"


def test_peak_age_claims_flip():
    table = evaluate(make_data(peak={"aoi": 7.0, "ucb": 6.5, "random": 6.0}))
    assert verdict(table, PEAK_AOI) == "does not hold"
    assert verdict(table, PEAK_UCB) == "does not hold"
    overlap = evaluate(make_data(peak={"aoi": 5.9, "ucb": 6.0, "random": 6.1}))
    assert verdict(overlap, PEAK_AOI) == "partly"
    assert verdict(overlap, PEAK_UCB) == "partly"


def test_age_claims_flip():
    table = evaluate(make_data(age={15: 4.0, 10: 2.5, 5: 1.8, 2: 1.2}))
    assert verdict(table, AGE_DEC) == "does not hold"
    assert verdict(table, NEAR_ONE) == "does not hold"
    assert verdict(table, SEVERAL) == "does not hold"
    middling = evaluate(make_data(age={15: 1.0, 10: 1.7, 5: 2.5, 2: 1.9}))
    assert verdict(middling, NEAR_ONE) == "partly"
    assert verdict(middling, SEVERAL) == "partly"
    assert verdict(middling, AGE_DEC) == "partly"


def test_without_runs_differences_are_at_most_partly():
    data = make_data()
    del data["runs"]
    table = evaluate(data)
    assert verdict(table, AGE_DEC) == "partly"
    assert verdict(table, MISSED_DEC) == "partly"
    assert "no across-run CI" in table.loc[table["claim"].str.contains(AGE_DEC), "measured"].iloc[0]
    # Level claims still use the point estimate.
    assert verdict(table, NEAR_ONE) == "holds"


def test_missed_and_floor_claims_flip():
    table = evaluate(make_data(missed={15: 3.0, 10: 2.0, 5: 4.0, 2: 9.0}))
    assert verdict(table, MISSED_DEC) == "partly"
    assert verdict(table, FULL) == "does not hold"
    # 1.2 missed: some, under twice the floor, but not ≈ it.
    assert verdict(evaluate(make_data(missed={**MISSED, 15: 1.2})), FULL) == "partly"
    # The verdict follows the unobservable targets counted in the runs, not the formula.
    table = evaluate(make_data(unobservable=1.4))
    assert verdict(table, FLOOR_LT1) == "does not hold"
    assert verdict(evaluate(make_data(unobservable=0.995)), FLOOR_LT1) == "partly"
    # Full feedback against the measured count: 0.75 missed is not ≈ 1.4 unobservable.
    assert verdict(table, FULL) == "partly"
    assert verdict(evaluate(make_data(missed={**MISSED, 15: -0.05})), FULL_SOME) == "does not hold"


def test_bound_claim_follows_the_measured_reports():
    assert verdict(evaluate(make_data(reports=8.1)), EIGHT) == "holds"  # within 5%
    assert verdict(evaluate(make_data(reports=9.5)), EIGHT) == "partly"
    assert verdict(evaluate(make_data(reports=12.0)), EIGHT) == "does not hold"
    data = make_data()
    del data["period_counts"]
    assert verdict(evaluate(data), EIGHT) == "not tested"


def test_spike_depends_on_start_mode_and_data():
    data = make_data()
    steady = evaluate(data, empty_start=False)
    assert verdict(steady, SPIKE) == "not tested"
    assert "steady state" in steady.loc[steady["claim"].str.contains(SPIKE), "measured"].iloc[0]
    assert verdict(evaluate(data, empty_start=True), SPIKE) == "holds"
    assert verdict(evaluate(make_data(spike=0.0), empty_start=True), SPIKE) == "does not hold"
    short = evaluate(make_data(n_periods=30), empty_start=True)
    assert verdict(short, SPIKE) == "not tested"


def test_turn_and_retirement_claims_flip():
    table = evaluate(make_data(turns_flagged=0.3))
    assert verdict(table, TURN) == "does not hold"
    assert verdict(table, OBS_TURNS) == "does not hold"
    assert verdict(table, RETIRE) == "holds"  # the other part has its own verdict
    assert verdict(evaluate(make_data(turns_flagged=0.6)), TURN) == "partly"
    late = evaluate(make_data(retire_delay=30))
    assert verdict(late, RETIRE) == "does not hold"
    assert verdict(late, OBS_TURNS) == "holds"
    data = make_data()
    data["retirements"] = data["retirements"].iloc[0:0]
    assert verdict(evaluate(data), RETIRE) == "not tested"


def test_fig1_inaccurate_track():
    df = fig1_table()
    df["x_est"] = df["x_true"] + 20.0
    data = make_data()
    data["fig1_single_track"] = df
    assert verdict(evaluate(data), ACCURATE) == "does not hold"


def test_no_data_means_not_tested():
    # No verdict rests on the parameters alone: without data, nothing is tested.
    table = evaluate({})
    for claim, v in zip(table["claim"], table["verdict"], strict=True):
        assert v == "not tested", claim


def test_rules_follow_the_module_thresholds(monkeypatch: pytest.MonkeyPatch):
    # The gap of C = 10 is ~1.2 pp; a 1 pp bar for "very slightly" makes it only partly.
    monkeypatch.setattr(cl, "VERY_SLIGHT_PP", 1.0)
    assert verdict(evaluate(make_data()), VERY_SLIGHT) == "partly"


@settings(max_examples=10, deadline=None)
@given(
    scales=st.lists(st.floats(0.5, 20.0), min_size=3, max_size=3),
    ages=st.lists(st.floats(1.0, 10.0), min_size=4, max_size=4),
)
def test_any_data_gives_valid_verdicts(scales: list[float], ages: list[float]):
    data = make_data(
        aoi_scale=scales[0],
        random_scale=scales[1],
        ucb=ecdf(scales[2]),
        age=dict(zip(CAPS, ages, strict=True)),
    )
    table = evaluate(data)
    assert set(table["verdict"]) <= set(VERDICTS)
    assert table["measured"].map(len).min() > 0
