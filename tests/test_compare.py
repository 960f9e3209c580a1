"""``crnsim compare``: the suite, the leaderboard's statistics, its files and its errors."""

from __future__ import annotations

import math
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from typer.testing import CliRunner

from crnsim.cli import app
from crnsim.errors import ConfigError
from crnsim.experiments import METRICS, make_tasks, run_seed
from crnsim.experiments.compare import (
    COMPARE_METRICS,
    LEADERBOARD_COLUMNS,
    SUITE,
    builtin_policies,
    leaderboard,
    load_scenario_file,
    mean_interval,
    run_compare,
    select_scenarios,
    suite_grid,
)
from crnsim.policies import available
from crnsim.scenario import Scenario
from crnsim.simulation import simulate
from tests.policies import user_policies

SMALL = "n_nodes = 6\ncapacity = 2\nbirth_rate = 0.05\nn_cpi = 80\n"


def small_file(tmp_path: Path, name: str = "small", text: str = SMALL) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


# --- the suite ------------------------------------------------------------------------------


def test_suite_is_extensions_section_6() -> None:
    assert list(SUITE) == [
        "paper",
        "tight",
        "maneuvering",
        "dense",
        "sparse",
        "large",
        "poor-sensors",
    ]
    sc = {name: s.scenario() for name, s in SUITE.items()}
    assert sc["paper"] == Scenario()
    assert sc["tight"].capacity == 2
    assert sc["maneuvering"].turn_prob == 0.05
    assert sc["dense"].mean_targets == pytest.approx(60)
    assert sc["sparse"].observe_prob == 0.1
    assert (sc["large"].n_nodes, sc["large"].capacity) == (60, 10)
    assert sc["large"].mean_targets == pytest.approx(80)
    assert sc["poor-sensors"].variance_scale == 10
    for name, s in sc.items():  # one change each from the paper's defaults
        assert s.n_cpi == 2000 and s.capacity in (5, 2, 10), name


def test_default_policies_are_every_builtin() -> None:
    names = builtin_policies()
    assert "aoi" in names and "ucb" in names and "round-robin" in names
    assert set(names) <= set(available())


def test_grid_puts_aoi_first_and_quick_is_small() -> None:
    grid = suite_grid(select_scenarios(), ["ucb"], runs=50)
    assert [g for g in grid.policies] == ["aoi", "ucb"]
    assert grid.runs == 50 and grid.base.n_cpi == 2000 and len(grid.points) == 7
    quick = suite_grid(select_scenarios(), ["ucb"], runs=50, quick=True)
    assert quick.runs == 5 and quick.base.n_cpi == 500
    # common random numbers: one seed per run index for every scenario and policy
    for task in make_tasks(quick):
        assert task.seed == run_seed(0, task.run)


def test_scenario_file_name_and_changes(tmp_path: Path) -> None:
    sc = load_scenario_file(small_file(tmp_path))
    assert sc.name == "small"
    assert sc.changes == {"n_nodes": 6, "capacity": 2, "birth_rate": 0.05, "n_cpi": 80}
    named = load_scenario_file(small_file(tmp_path, "x", 'name = "mine"\n[scenario]\n' + SMALL))
    assert named.name == "mine" and named.changes["n_nodes"] == 6


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("n_nodes = 0\n", "n_nodes"),
        ("bogus = 1\n", "bogus"),
        ("n_nodes = [\n", "malformed TOML"),
        ('name = "paper"\n' + SMALL, "already taken"),
        ("name = 3\n", "field 'name'"),
    ],
)
def test_bad_scenario_files(tmp_path: Path, text: str, message: str) -> None:
    path = small_file(tmp_path, "bad", text)
    with pytest.raises(ConfigError, match=message) as err:
        select_scenarios((), [path])
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_unknown_and_duplicate_scenarios(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown scenario 'huge'"):
        select_scenarios(["huge"])
    same = small_file(tmp_path, "same", "capacity = 2\n")  # is 'tight'
    with pytest.raises(ConfigError, match="same as scenario 'tight'"):
        select_scenarios(["tight"], [same])


def test_quick_cannot_merge_two_scenarios(tmp_path: Path) -> None:
    long = select_scenarios(["paper"], [small_file(tmp_path, "long", "n_cpi = 3000\n")])
    suite_grid(long, ["aoi"], runs=2)
    with pytest.raises(ConfigError, match="'long': the same as scenario 'paper' with --quick"):
        suite_grid(long, ["aoi"], runs=2, quick=True)


# --- the statistics, against a direct computation -------------------------------------------


def small_runs() -> pd.DataFrame:
    """Two scenarios × three policies × 5 runs of made-up metrics (NaN in one run)."""
    rng = np.random.default_rng(3)
    rows = []
    for scenario in ("s1", "s2"):
        for k, policy in enumerate(("aoi", "b", "full")):
            for run in range(5):
                rows.append(
                    {
                        "scenario": scenario,
                        "policy": policy,
                        "run": run,
                        **{m: float(rng.normal(10 + k, 1 + run)) for m in COMPARE_METRICS},
                    }
                )
    table = pd.DataFrame(rows).sample(frac=1.0, random_state=1)  # any row order
    table.loc[(table.scenario == "s2") & (table.policy == "b") & (table.run == 2), "mean_age"] = (
        np.nan
    )
    return table


def direct(values: list[float]) -> tuple[float, float, float]:
    """Mean and 95% t-interval written out: mean ± t_{0.975, n−1} · s / √n."""
    x = np.array(values, dtype=float)
    n = len(x)
    s = math.sqrt(sum((v - x.mean()) ** 2 for v in x) / (n - 1))
    t = {4: 2.7764451051977987, 3: 3.1824463052842638}[n - 1]
    return float(x.mean()), float(x.mean() - t * s / math.sqrt(n)), float(x.mean() + t * s / n**0.5)


def test_intervals_and_paired_differences_match_a_direct_computation() -> None:
    runs = small_runs()
    board = leaderboard(runs)
    assert list(board.columns) == list(LEADERBOARD_COLUMNS)
    assert len(board) == 2 * 3 * len(COMPARE_METRICS)
    for row in board.itertuples():
        own = runs[(runs.scenario == row.scenario) & (runs.policy == row.policy)]
        ref = runs[(runs.scenario == row.scenario) & (runs.policy == "aoi")]
        own = own.sort_values("run")[["run", row.metric]].dropna()
        mean, lo, hi = direct(own[row.metric].tolist())
        assert row.n_runs == len(own)
        assert (row.mean, row.ci_low, row.ci_high) == pytest.approx((mean, lo, hi), rel=1e-12)
        pairs = own.merge(ref[["run", row.metric]], on="run", suffixes=("", "_ref"))
        d = (pairs[row.metric] - pairs[f"{row.metric}_ref"]).tolist()
        if row.policy == "aoi":
            assert (row.diff, row.diff_low, row.diff_high) == (0.0, 0.0, 0.0)
            assert not row.diff_excludes_0
            continue
        dm, dlo, dhi = direct(d)
        assert (row.diff, row.diff_low, row.diff_high) == pytest.approx((dm, dlo, dhi), rel=1e-9)
        assert row.diff_excludes_0 == (dlo > 0 or dhi < 0)
        # the same as scipy's paired t-test interval
        ci = stats.ttest_rel(pairs[row.metric], pairs[f"{row.metric}_ref"]).confidence_interval()
        assert (row.diff_low, row.diff_high) == pytest.approx((ci.low, ci.high), rel=1e-9)
    nan_row = board[(board.scenario == "s2") & (board.policy == "b") & (board.metric == "mean_age")]
    assert nan_row.n_runs.item() == 4  # the NaN run is left out, and out of the pairs


def test_ranks_follow_the_direction_of_each_metric() -> None:
    board = leaderboard(small_runs())
    for (_, metric), g in board.groupby(["scenario", "metric"]):
        higher = metric == "frac_under_5m"
        assert set(g.better) == {"higher" if higher else "lower"}
        order = g.sort_values("mean", ascending=not higher).policy.tolist()
        assert g.set_index("policy").loc[order, "rank"].tolist() == [1, 2, 3]
        # full polls every node: a bound, ranked but not among the feasible policies
        feasible = g[g.policy != "full"].sort_values("mean", ascending=not higher)
        assert feasible["rank_feasible"].tolist() == [1, 2]
        assert g[g.policy == "full"]["rank_feasible"].isna().all()
        assert g[g.best].policy.tolist() == feasible.policy.tolist()[:1]


def test_one_value_has_no_interval() -> None:
    n, mean, lo, hi = mean_interval([2.0])
    assert (n, mean) == (1, 2.0) and math.isnan(lo) and math.isnan(hi)
    n, mean, lo, hi = mean_interval([1.0, np.nan, 3.0])
    assert n == 2 and mean == 2.0
    assert hi - mean == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))


# --- end to end -----------------------------------------------------------------------------


@pytest.mark.slow
def test_compare_writes_the_leaderboard_and_resumes_to_it(tmp_path: Path) -> None:
    files = [small_file(tmp_path), small_file(tmp_path, "other", SMALL + "turn_prob = 0.05\n")]
    kw = dict(policies=["aoi", "random", "ucb:c=2"], scenario_files=files, runs=3, seed=5)
    first = run_compare(tmp_path / "a", workers=1, progress=False, **kw)
    out = tmp_path / "a"
    for name in ("leaderboard.parquet", "runs.parquet", "leaderboard.md", "leaderboard.html"):
        assert (out / name).is_file(), name
    for metric in COMPARE_METRICS:
        assert (out / f"{metric}.png").stat().st_size > 0 and (out / f"{metric}.pdf").is_file()
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 2 * 3 * 3 and set(runs.scenario) == {"small", "other"}
    assert {"policy", "run", "seed", *METRICS} <= set(runs.columns)
    # a run of the table is crnsim.simulate with that run's seed
    one = runs[(runs.scenario == "other") & (runs.policy == "random") & (runs.run == 1)]
    sc = Scenario(**{**first["scenarios"][1].changes})
    again = simulate(sc, "random", seed=run_seed(5, 1)).summary()
    assert one.mean_gospa.item() == again["mean_gospa"]
    board = pd.read_parquet(out / "leaderboard.parquet")
    pd.testing.assert_frame_equal(board, leaderboard(runs))
    md = (out / "leaderboard.md").read_text()
    assert "## small" in md and "## other" in md and "ucb:c=2" in md and "QUICK" not in md
    assert "resumed | no" in md
    page = (out / "leaderboard.html").read_text()
    assert page.count("data:image/png;base64,") == len(COMPARE_METRICS)
    assert 'src="' not in page.replace('src="data:', "")  # nothing outside the file

    # interrupted: a copy of the store with some tasks lost, resumed, gives the same board
    part = tmp_path / "b"
    shutil.copytree(out, part, ignore=shutil.ignore_patterns(".lock"))
    stored = sorted((part / ".store").glob("g*.parquet"))
    for path in stored[::2]:
        path.unlink()
    res = run_compare(part, workers=2, progress=False, resume=True, **kw)
    assert 0 < res["simulated"] < len(runs)
    pd.testing.assert_frame_equal(pd.read_parquet(part / "leaderboard.parquet"), board)
    pd.testing.assert_frame_equal(pd.read_parquet(part / "runs.parquet"), runs)
    assert "resumed | yes:" in (part / "leaderboard.md").read_text()


@pytest.fixture
def mymod(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    site = tmp_path / "user"
    site.mkdir()
    shutil.copy(user_policies.__file__, site / "mymod.py")
    monkeypatch.syspath_prepend(str(site))
    path = os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    monkeypatch.setenv("PYTHONPATH", path)
    yield
    sys.modules.pop("mymod", None)


@pytest.mark.slow
def test_cli_quick_with_a_user_policy(tmp_path: Path, mymod: None) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        [
            "compare",
            "--quick",
            "--policy",
            "mymod:LeastPolled",
            "--policy",
            "round-robin",
            "--scenario-file",
            str(small_file(tmp_path)),
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        env={"COLUMNS": "80"},
    )
    assert res.exit_code == 0, res.output
    assert res.output.lstrip().startswith("QUICK MODE")
    board = pd.read_parquet(out / "leaderboard.parquet")
    assert list(dict.fromkeys(board.policy)) == ["aoi", "mymod:LeastPolled", "round-robin"]
    md = (out / "leaderboard.md").read_text()
    assert md.splitlines()[2].startswith("> **QUICK MODE")
    assert "mymod:LeastPolled" in md
    assert max(len(line) for line in res.output.splitlines()) <= 80


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "huge"], "unknown scenario 'huge'"),
        (["--policy", "nosuch"], "nosuch"),
        (["--policy", "ucb:bogus=1"], "bogus"),
        (["--runs", "0"], "--runs"),
        (["--scenario-file", "missing.toml"], "missing.toml"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2_nothing_written(
    tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["compare", *args, "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith("crnsim: error:")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_cli_malformed_scenario_file(tmp_path: Path) -> None:
    bad = small_file(tmp_path, "bad", "n_nodes = 'many'\n")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["compare", "--scenario-file", str(bad), "--out", str(out)])
    assert res.exit_code == 2 and "bad.toml" in res.output and "n_nodes" in res.output
    assert not out.exists()


def test_a_policy_over_its_budget_is_marked_and_never_ranked() -> None:
    runs = small_runs()
    runs["budget"] = 2
    load = {"aoi": 2.0, "b": 2.0 * 1.021, "full": 15.0}  # b: 2.1% over C
    runs["mean_load"] = runs["policy"].map(load) + 0.01 * runs["run"] - 0.02
    runs["load_sd"] = 0.5
    board = leaderboard(runs)
    per = board.drop_duplicates(["scenario", "policy"]).set_index(["scenario", "policy"])
    assert per.loc[("s1", "b"), "load"] == pytest.approx(2.0 * 1.021)
    assert per.loc[("s1", "b"), "load_sd"] == 0.5 and per.loc[("s1", "b"), "budget"] == 2
    assert per["over_budget"].groupby("policy").all().to_dict() == {
        "aoi": False,
        "b": True,
        "full": True,
    }
    assert set(board[board.policy == "b"].note) == {"over budget"}
    assert set(board[board.policy == "full"].note) == {"polls all M nodes"}
    # b has the best mean of every lower-is-better metric in some scenario; never ranked
    assert board[board.policy == "b"]["rank_feasible"].isna().all()
    assert not board[board.policy == "b"]["best"].any()
    assert board[board.best].policy.unique().tolist() == ["aoi"]
    # 2% over is still within budget
    runs["mean_load"] = runs["policy"].map({"aoi": 2.0, "b": 2.04, "full": 15.0})
    board = leaderboard(runs)
    assert not board[board.policy == "b"]["over_budget"].any()
    assert board[board.policy == "b"]["rank_feasible"].notna().all()


def test_the_leaderboard_files_show_load_and_set_over_budget_policies_apart(
    tmp_path: Path,
) -> None:
    from crnsim.experiments.leaderboard import console_summary, markdown

    runs = small_runs()
    runs["budget"] = 2
    runs["mean_load"] = runs["policy"].map({"aoi": 2.0, "b": 6.5, "full": 15.0})
    runs["load_sd"] = runs["policy"].map({"aoi": 0.0, "b": 5.18, "full": 0.0})
    runs["mean_gospa"] = runs["policy"].map({"aoi": 90.0, "b": 70.0, "full": 28.0})
    board = leaderboard(runs)
    grid = suite_grid(select_scenarios(["paper"]), ["aoi"], runs=5)
    md = markdown(board, scenarios=[], grid=grid, provenance={}, figures=[], quick=False)
    table = md.split("## s1")[1].split("## ")[0]
    lines = [line for line in table.splitlines() if line.startswith("| ")]
    assert lines[0].endswith("| load (mean ± sd) |")
    assert lines[-1].startswith("| b [over budget]")  # listed last
    assert lines[-1].endswith("| 6.50 ± 5.18 (over C = 2) |")
    assert "**" not in lines[-1]
    assert lines[1].startswith("| aoi (reference)") and lines[1].endswith("| 2.00 ± 0.00 |")
    from rich.console import Console

    console = Console(width=80, record=True)
    console.print(console_summary(board, 5))
    text = console.export_text()
    assert "aoi 90.0" in text and "b 70.0" not in text


def test_a_metric_figure_costs_the_same_per_scenario() -> None:
    """Panels on a fixed grid: no shared axes and no layout engine, whose cost grew faster
    than the number of scenarios (32 scenarios took 4.8× as long as 8)."""
    from crnsim.experiments.leaderboard import metric_figure

    runs = pd.concat([small_runs().assign(scenario=lambda d, i=i: d.scenario + f"-{i}")
                      for i in range(5)])  # fmt: skip
    fig = metric_figure(leaderboard(runs), "mean_gospa", runs=5, quick=False)
    axes = fig.get_axes()
    assert len(axes) == 10 and fig.get_layout_engine() is None
    assert all(len(ax.get_shared_y_axes().get_siblings(ax)) == 1 for ax in axes)
    assert {ax.get_title() for ax in axes} == {f"s{j}-{i}" for j in (1, 2) for i in range(5)}
    boxes = [ax.get_position() for ax in axes]
    assert all(0 <= b.x0 < b.x1 <= 1 and 0 <= b.y0 < b.y1 <= 1 for b in boxes)
    for i, a in enumerate(boxes):  # panels do not overlap
        for b in boxes[:i]:
            assert a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0
