"""A sweep's summaries: 95% intervals in its table, its terminal table and its metric figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from rich.console import Console
from scipy import stats

from crnsim import plots
from crnsim.console import INTERVAL_NOTE, summary_table
from crnsim.experiments.grid import METRICS
from crnsim.experiments.sweep_figures import (
    METRIC_ORDER,
    metric_figure,
    summary_rows,
)
from crnsim.experiments.sweep_figures import (
    summary_table as sweep_summary,
)
from tests.test_readers import identity, problems

RUNS = 6


def runs_table(fields: dict[str, list]) -> pd.DataFrame:
    """A per-run table of a grid over ``fields`` × two policies, metrics drawn at random."""
    rng = np.random.default_rng(3)
    points = pd.MultiIndex.from_product(list(fields.values()), names=list(fields)).to_frame(
        index=False
    )
    rows = []
    for point in points.to_dict("records"):
        for policy in ("aoi", "random"):
            for run in range(RUNS):
                base = 10.0 * (policy == "random") + sum(float(v) for v in point.values())
                rows.append(
                    {
                        **point,
                        "policy": policy,
                        "run": run,
                        **{m: base + rng.normal(0, 1 + i) for i, m in enumerate(METRICS)},
                    }
                )
    return pd.DataFrame(rows)


def test_the_table_holds_each_metrics_t_interval_gospa_first():
    table = runs_table({"capacity": [2, 5], "update_prob": [0.25, 0.5]})
    summary = sweep_summary(table, ["capacity", "update_prob"])
    assert summary["metric"].iloc[0] == "mean_gospa"
    assert set(summary["metric"]) == set(METRICS)
    assert len(summary) == 4 * 2 * len(METRICS)
    for _, r in summary.sample(10, random_state=0).iterrows():
        v = table.loc[
            (table["capacity"] == r["capacity"])
            & (table["update_prob"] == r["update_prob"])
            & (table["policy"] == r["policy"]),
            r["metric"],
        ].to_numpy(float)
        half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
        assert r["n"] == RUNS
        assert r["mean"] == pytest.approx(v.mean())
        assert (r["ci_low"], r["ci_high"]) == pytest.approx((v.mean() - half, v.mean() + half))


def test_the_terminal_table_prints_each_interval():
    table = runs_table({"capacity": [2, 5]})
    rows = summary_rows(sweep_summary(table, ["capacity"]), ["capacity"])
    assert len(rows) == 4
    assert all(f"{m}_half" in r and r[f"{m}_half"] > 0 for r in rows for m in METRICS)
    console = Console(width=140, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(summary_table("sweep", rows, ["capacity", "policy"], width=140))
    text = console.export_text()
    first = rows[0]
    gospa = f"{first['mean_gospa']:.1f} ± {first['mean_gospa_half']:.1f}"
    assert gospa in text and INTERVAL_NOTE in text
    assert text.count("±") >= 6 * len(rows)


@pytest.mark.parametrize(
    "fields",
    [{"capacity": [2, 5, 10]}, {"capacity": [2, 5], "update_prob": [0.25, 0.5]}, {}],
    ids=["one variable", "two variables", "policies only"],
)
def test_each_metric_against_each_grid_variable_with_its_intervals(fields):
    table = runs_table(fields) if fields else runs_table({"x": [0]}).drop(columns="x")
    names = list(fields)
    summary = sweep_summary(table, names)
    with plots.style("ieee"):
        fig = metric_figure(summary, "mean_gospa", names, runs=RUNS)
        assert not problems(fig), problems(fig)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_xlabel() for ax in panels] == (names or ["policy"])
    gospa = summary[summary["metric"] == "mean_gospa"]
    for ax in panels:
        bars = ax.containers
        # One line per policy and value of the other variables, each point with its interval.
        others = [f for f in names if f != ax.get_xlabel()]
        assert len(bars) == len(gospa.groupby([*others, "policy"]))
        styles = [identity(bar[0]) for bar in bars]
        assert len(set(styles)) == len(styles)
        for bar in bars:
            segments = bar[2][0].get_segments()
            lows = sorted(round(float(s[0][1]), 6) for s in segments)
            highs = sorted(round(float(s[1][1]), 6) for s in segments)
            ys = bar[0].get_ydata()
            want = gospa[gospa["mean"].round(6).isin(np.round(np.asarray(ys, float), 6))]
            assert lows == sorted(want["ci_low"].round(6)) and highs == sorted(
                want["ci_high"].round(6)
            )
        # No two points at one x: lines are spread sideways, so no interval hides another.
        xs = np.concatenate([bar[0].get_xdata() for bar in bars])
        assert len(set(np.round(xs, 9))) == len(xs)
    assert "95% interval" in fig.get_suptitle()


def test_the_metrics_are_drawn_gospa_first():
    assert METRIC_ORDER[0] == "mean_gospa" and set(METRIC_ORDER) == set(METRICS)
