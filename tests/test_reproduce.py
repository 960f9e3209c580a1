import re

import numpy as np
import pandas as pd
import pytest

from crnsim.paper.reproduce import turn_flags
from crnsim.scenario import Scenario
from crnsim.tables import mean_ci


def test_turn_flags_on_a_synthetic_trace():
    # Target 0 turns in CPI 5 (|Δv| = 6 m/CPI, large); target 1 turns in CPI 3 (1 m/CPI).
    cpis = np.arange(12)
    v0 = np.where(cpis < 5, 1.0, 7.0)
    v1 = np.where(cpis < 3, 2.0, 3.0)
    truth = pd.concat(
        [
            pd.DataFrame({"cpi": cpis, "target_id": 0, "x": 0.0, "y": 0.0, "vx": v0, "vy": 0.0}),
            pd.DataFrame({"cpi": cpis, "target_id": 1, "x": 0.0, "y": 0.0, "vx": v1, "vy": 0.0}),
        ]
    )
    meas = pd.DataFrame(
        {"cpi": [6, 6, 4], "node": [0, 1, 2], "target_id": [0, 0, 1], "zx": 0.0, "zy": 0.0,
         "variance": 1.0}
    )  # fmt: skip
    tracks = pd.DataFrame(
        {
            "cpi": [8, 20, 4],
            "node": [0, 1, 2],
            "target_id": [0, 0, 1],
            "x": 0.0, "y": 0.0, "vx": 0.0, "vy": 0.0,
            "innovation": [6.0, 9.0, 1.0],
        }
    )  # fmt: skip
    got = turn_flags({"truth": truth, "measurements": meas, "node_tracks": tracks},
                     Scenario(n_cpi=30))  # fmt: skip
    got = got.sort_values(["target_id", "node"], ignore_index=True)
    # Node 0 flags 3 CPIs after the turn; node 1 only 15 CPIs after (outside the window of
    # 10); node 2's innovation stays under d_I = 5.
    assert got[["target_id", "node", "cpi"]].values.tolist() == [[0, 0, 5], [0, 1, 5], [1, 2, 3]]
    assert got["flagged"].tolist() == [True, False, False]
    assert got["big"].tolist() == [True, True, False]
    np.testing.assert_allclose(got["dv"], [6.0, 6.0, 1.0])


def test_mean_ci_by_hand():
    # Mean 2, sd 1, n = 3: half-width t(0.975, 2) · 1/√3 = 4.3027 · 0.5774 = 2.4841.
    mean, lo, hi = mean_ci(np.array([[1.0], [2.0], [3.0]]))
    np.testing.assert_allclose(mean, [2.0])
    np.testing.assert_allclose(hi - mean, [2.4841], atol=1e-4)
    np.testing.assert_allclose(mean - lo, hi - mean)


def test_mean_ci_of_one_value_or_none_is_quiet():
    # One run: the interval is the mean itself; no runs: NaN. Neither warns (a sweep with
    # runs = 1 printed numpy's "Degrees of freedom <= 0" to the user).
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mean, lo, hi = mean_ci(np.array([[1.0, np.nan, 4.0], [np.nan, np.nan, 6.0]]))
    np.testing.assert_allclose(mean[[0, 2]], [1.0, 5.0])
    np.testing.assert_allclose(lo[0], 1.0)
    np.testing.assert_allclose(hi[0], 1.0)
    assert np.isnan(mean[1]) and np.isnan(lo[1]) and np.isnan(hi[1])
    # Two values 4, 6: sd √2, half-width t(0.975, 1) · √2/√2 = 12.706.
    np.testing.assert_allclose(hi[2] - mean[2], 12.7062, atol=1e-4)


def test_turn_claim_verdict_follows_the_data():
    from crnsim.paper.claims import evaluate_claims

    def verdict(flagged, big):
        table = pd.DataFrame({"dv": 1.0, "big": big, "flagged": flagged})
        claims = evaluate_claims({"turn_flags": table}, 15, 20.0, 0.2)
        row = claims[claims["claim"].str.contains("changes velocity")]
        assert len(row) == 1
        return row["verdict"].iloc[0]

    assert verdict([True] * 10, [False] * 10) == "holds"
    assert verdict([True] * 3 + [False] * 7, [True] * 3 + [False] * 7) == "partly"
    assert verdict([True] * 2 + [False] * 8, [False] * 10) == "does not hold"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory):
    """A tiny reproduction (2 runs of 600 CPIs), run once, then resumed."""
    from crnsim.paper.reproduce import run_reproduce

    out = tmp_path_factory.mktemp("tiny") / "paper"
    first = run_reproduce(out, runs=2, quick=True, workers=1, progress=False)
    second = run_reproduce(out, runs=2, quick=True, workers=1, progress=False, resume=True)
    return out, first, second


@pytest.mark.slow
def test_sampled_runs_are_the_grid_runs_and_feed_fig4(tiny):
    out, _, _ = tiny
    counts = pd.read_parquet(out / "period_counts.parquet")
    assert counts["same_as_grid"].all()
    dist = pd.read_parquet(out / "fig4_peak_age_dist.parquet")
    assert set(dist["policy"]) == {"aoi", "ucb", "random"}
    np.testing.assert_allclose(dist.groupby("policy")["share"].sum(), 1.0)


@pytest.mark.slow
def test_fig1_track_is_picked_from_the_data_with_a_flagged_turn(tiny):
    out, _, _ = tiny
    track = pd.read_parquet(out / "fig1_single_track.parquet")
    flags = pd.read_parquet(out / "turn_flags.parquet")
    node, target = track.attrs["node"], track.attrs["target_id"]
    mine = flags[(flags["node"] == node) & (flags["target_id"] == target)]
    assert mine["flagged"].any()  # the node flags one of this target's turns
    assert "turn" in set(track["cause"]) and track["turn"].any()
    causes = track.loc[track["flag"], "cause"]
    assert causes.isin(["birth", "turn", "retirement", "innovation"]).all()


@pytest.mark.slow
def test_quick_report_says_so_first_and_provenance_survives_resume(tiny):
    out, first, second = tiny
    text = (out / "report.md").read_text(encoding="utf-8")
    assert text.splitlines()[4].startswith("> **Quick run: 2 runs of 600 CPIs")
    assert "| Resumed | True |" in text and "| Sessions | 2 |" in text
    total = first["wall_time"] + second["wall_time"]
    shown = float(re.search(r"\| Wall time \| ([\d.]+) s", text).group(1))
    assert shown == pytest.approx(total, abs=0.2)
    # The bound's verdict rests on measured reports, not on the arithmetic alone.
    assert "N̄ p_o C = 20 × 0.2 × 2 = 8.00. Measured" in text


@pytest.mark.slow
def test_real_report_in_a_browser(tiny, tmp_path):
    from tests.test_report_browser import CHROMIUM, render

    if CHROMIUM is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium)")
    out, _, _ = tiny
    res = render(out / "report.html", 1000, tmp_path)
    assert res["images"] == 6 and res["broken"] == []
    assert res["scroll"] <= res["viewport"] and res["wide"] == [], res


def test_the_paper_setting_is_unchanged_by_the_options():
    from crnsim.paper.reproduce import PAPER_CAPACITIES, PAPER_POLICIES, paper_grid
    from crnsim.paper.setting import capacities, changes_from_paper
    from crnsim.scenario import Scenario

    assert capacities(15) == PAPER_CAPACITIES == (15, 10, 5, 2)
    grid = paper_grid(Scenario(), 3, 0)
    swept = [(i, "aoi") for i in range(4)]
    assert grid.combos() == [*swept, (2, "ucb"), (2, "random")]
    assert grid.policies == list(PAPER_POLICIES)
    assert changes_from_paper(list(PAPER_POLICIES), Scenario()) == ""
    assert changes_from_paper(list(PAPER_POLICIES), Scenario(n_cpi=600), quick=True) == ""


def test_other_policies_and_scenarios_keep_the_paper_layout(tmp_path):
    from crnsim.errors import ConfigError
    from crnsim.paper.reproduce import paper_grid, run_reproduce
    from crnsim.paper.setting import capacities, changes_from_paper
    from crnsim.scenario import Scenario

    assert capacities(8) == (8, 5, 2) and capacities(30) == (30, 10, 5, 2)
    grid = paper_grid(Scenario(n_nodes=8), 2, 0, ["round-robin", "ucb:c=2"])
    swept = [(i, "round-robin") for i in range(3)]
    assert grid.combos() == [*swept, (1, "ucb:c=2")]
    with pytest.raises(ConfigError, match="n_nodes must be at least 5"):
        paper_grid(Scenario(n_nodes=4, capacity=2), 2, 0)
    with pytest.raises(ConfigError, match="--policy ucb is given twice"):
        run_reproduce(tmp_path / "r", policies=["ucb", "random", "ucb"], quick=True)
    with pytest.raises(ConfigError, match="n_nodes must be at least 5"):
        run_reproduce(tmp_path / "r", scenario=Scenario(n_nodes=3, capacity=1), quick=True)
    assert not (tmp_path / "r").exists()  # refused before the results folder
    said = changes_from_paper(["round-robin", "ucb:c=2"], Scenario(n_nodes=8, capacity=3))
    assert "round-robin takes AoI's place" in said and "with ucb:c=2" in said
    assert "n_nodes = 8 (paper: 15)" in said and "capacity = " not in said  # C is swept


@pytest.mark.slow
def test_reproduce_with_your_policy_and_scenario(tmp_path):
    from typer.testing import CliRunner

    from crnsim.cli import app

    cfg = tmp_path / "mine.toml"
    cfg.write_text("n_nodes = 8\nobserve_prob = 0.5\n")
    out = tmp_path / "mine"
    args = ["reproduce", "--quick", "--runs", "2", "--workers", "1", "--out", str(out)]
    args += ["--policy", "tests.policies.user_policies:LeastPolled", "--policy", "random"]
    res = CliRunner().invoke(app, [*args, "--config", str(cfg)])
    assert res.exit_code == 0, res.output
    runs = pd.read_parquet(out / "runs.parquet")
    mine = "tests.policies.user_policies:LeastPolled"
    assert set(runs["policy"]) == {mine, "random"} and "aoi" not in set(runs["policy"])
    assert sorted(runs.loc[runs["policy"] == mine, "capacity"].unique()) == [2, 5, 8]
    assert set(runs.loc[runs["policy"] == "random", "capacity"]) == {5}
    assert set(pd.read_parquet(out / "fig4_peak_age.parquet")["policy"]) == {mine, "random"}
    for stem in ("fig1_single_track", "fig2_capacity_ecdf", "fig3_policy_ecdf", "fig6_targets"):
        assert (out / f"{stem}.png").is_file()
    report = (out / "report.md").read_text(encoding="utf-8")
    assert f"{mine} takes AoI's place" in report
    assert "n_nodes = 8 (paper: 15)" in report and "observe_prob = 0.5" in report
    assert "not tested" in report  # the claims about AoI against random: no AoI ran
