import json
import subprocess
import sys

import pandas as pd
import pytest
from typer.testing import CliRunner

from crnsim.cli import app

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_run_prints_a_summary_and_writes_tables(tmp_path):
    out = tmp_path / "o"
    res = run("run", "--n-cpi", "200", "--seed", "2", "--out", str(out), "--trace")
    assert res.exit_code == 0, res.output
    assert "error" in res.output and "< 5 m" in res.output and "aoi" in res.output
    for name in (
        "periods",
        "errors",
        "tracks",
        "peaks",
        "nodes",
        "truth",
        "measurements",
        "node_tracks",
        "flags",
    ):
        assert (out / f"{name}.parquet").is_file()
    meta = json.loads((out / "scenario.json").read_text())
    assert meta["seed"] == 2 and meta["scenario"]["n_cpi"] == 200
    periods = pd.read_parquet(out / "periods.parquet")
    assert {
        "t",
        "cpi",
        "n_targets",
        "n_tracks",
        "n_missed",
        "mean_age",
        "n_available",
        "selected",
    } <= set(periods.columns)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left
    # the load beside C: here C = 5 in every period
    assert "C = 5 (load 5.00 ± 0.00 reports per period)" in " ".join(res.output.split())
    assert meta["summary"]["mean_load"] == 5.0


def test_full_feedback_is_said():
    res = run("run", "--n-cpi", "100", "--capacity", "20")
    assert res.exit_code == 0 and "full feedback" in res.output


def test_options_and_config(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("observe_prob = 0.5\nfusion = 'information'\nn_cpi = 150\n")
    res = run(
        "run",
        "--config",
        str(cfg),
        "--policy",
        "aoi",
        "--method",
        "hungarian",
        "--nodes",
        "6",
        "--capacity",
        "2",
    )
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "M = 6, C = 2 (load 2.00 ± 0.00 reports per period), 150 CPIs" in text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--capacity", "0"], "capacity"),
        (["--nodes", "0"], "n_nodes"),
        (["--n-cpi", "-3"], "n_cpi"),
        (["--policy", "nope"], "nope"),
        (["--method", "nope"], "nope"),
        (["--policy", "ucb", "--method", "hungarian"], "method"),
        (["--config", "/no/such.toml"], "such.toml"),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, args, needle):
    out = tmp_path / "out"
    res = run("run", *args, "--out", str(out))
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], res.output
    assert "Traceback" not in res.output
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("observe_prob = 1.5\n", "observe_prob"),
        ("bogus = 1\n", "bogus"),
        ("speed_min = 9\n", "speed_min"),
        ("capacity = \n", "malformed"),
        ("retire_prob = -0.1\n", "retire_prob"),
    ],
)
def test_bad_config_file(tmp_path, text, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    res = run("run", "--config", str(cfg))
    assert res.exit_code == 2
    assert "bad.toml" in res.output and needle in res.output


def test_unreadable_config(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    res = run("run", "--config", str(d))
    assert res.exit_code == 2 and "dir.toml" in res.output


def test_bad_sweep_file(tmp_path):
    s = tmp_path / "s.toml"
    s.write_text("runs = 2\n[grid]\ncapacity = [0]\n")
    out = tmp_path / "out"
    res = run("sweep", str(s), "--out", str(out))
    assert res.exit_code == 2 and "grid.capacity" in res.output
    assert not out.exists()


def test_sweep_writes_runs_and_plots(tmp_path):
    s = tmp_path / "s.toml"
    s.write_text(
        'runs = 2\nseed = 1\npolicies = ["aoi", "random"]\n[scenario]\nn_cpi = 200\n'
        "[grid]\ncapacity = [2, 5]\n"
    )
    out = tmp_path / "out"
    res = run("sweep", str(s), "--out", str(out), "--workers", "1")
    assert res.exit_code == 0, res.output
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 8
    assert {"capacity", "policy", "run", "seed", "mean_error", "mean_peak_age"} <= set(runs)
    for stem in ("ecdf", "age", "mean_gospa", "mean_error", "frac_under_5m", "mean_missed"):
        assert (out / f"{stem}.png").is_file() and (out / f"{stem}.pdf").is_file()
    summary = pd.read_csv(out / "summary.csv")
    assert {"capacity", "policy", "metric", "mean", "ci_low", "ci_high", "n"} <= set(summary)
    assert (summary["ci_low"] <= summary["mean"]).all() and (summary["n"] == 2).all()

    # --no-figures: every file but the figures, the same tables.
    bare = tmp_path / "bare"
    res = run("sweep", str(s), "--out", str(bare), "--workers", "1", "--no-figures")
    assert res.exit_code == 0, res.output

    def files(folder):
        return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}

    drawn = {f for f in files(out) if f.endswith((".png", ".pdf"))}
    assert len(drawn) == 2 * 10  # ecdf, age and each of the eight metrics
    assert files(bare) == files(out) - drawn
    for name in ("runs.parquet", "summary.parquet", "ecdf.parquet", "age.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(bare / name), pd.read_parquet(out / name))


def test_reproduce_bad_runs_exit_2(tmp_path):
    res = run("reproduce", "--runs", "0", "--out", str(tmp_path / "r"))
    assert res.exit_code == 2 and "runs" in res.output
    assert not (tmp_path / "r").exists()


def test_module_entry_point_and_version():
    res = subprocess.run(
        [sys.executable, "-m", "crnsim", "--version"], capture_output=True, text=True, check=True
    )
    assert res.stdout.startswith("crnsim ")


def test_policy_options_reach_the_policy():
    res = run(
        "run", "--n-cpi", "150", "--policy", "ucb", "--reward", "mean", "--exploration", "0.5"
    )
    assert res.exit_code == 0, res.output
    res = run("run", "--n-cpi", "150", "--age", "incremented", "--engine", "numpy")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--policy", "ucb", "--age", "incremented"], "--age"),
        (["--reward", "mean"], "--reward"),
        (["--policy", "ucb", "--reward", "median"], "median"),
        (["--age", "older"], "older"),
        (["--engine", "gpu"], "gpu"),
    ],
)
def test_bad_policy_options(args, needle):
    res = run("run", "--n-cpi", "50", *args)
    assert res.exit_code == 2 and needle in res.output


def test_each_ignored_or_implied_option_says_what_happens_in_one_line(tmp_path):
    res = run("run", "--n-cpi", "100", "--trace")
    assert res.exit_code == 0
    notes = [line for line in res.output.splitlines() if line.startswith("crnsim: note:")]
    assert notes == [
        "crnsim: note: --trace without --out: nothing would keep the per-CPI tables, so none "
        "are made"
    ]
    res = run("run", "--n-cpi", "100", "--capacity", "20")
    assert (
        "crnsim: note: C = 20 > M = 15: each update period polls all 15 nodes (full " in res.output
    )
    res = run("run", "--n-cpi", "100", "--policy", "full", "--capacity", "5")
    assert "--policy full polls all M = 15 nodes; --capacity 5 is ignored" in res.output
    assert "C = 15" in res.output


@pytest.mark.slow
def test_terminal_output_is_whole_at_80_columns(tmp_path):
    code = (
        "import sys; from crnsim.cli import main; "
        "sys.argv = ['crnsim', 'run', '--n-cpi', '100', '--policy', 'aoi', "
        "'--method', 'coverage-greedy']; main()"
    )
    env = {"COLUMNS": "80", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout
    assert max(len(line) for line in out.splitlines()) <= 80
    assert "aoi:method=coverage-greedy" in out and "…" not in out


def test_animate_writes_a_gif_of_a_tiny_run(tmp_path):
    from PIL import Image

    out = tmp_path / "a" / "run.gif"
    res = run("animate", str(out), "--n-cpi", "40", "--frames", "4", "--fps", "4")
    assert res.exit_code == 0, res.output
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 4
    assert [p.name for p in out.parent.iterdir()] == ["run.gif"]  # no temporary file left


def test_animate_bad_suffix_is_one_line_exit_2(tmp_path):
    res = run("animate", str(tmp_path / "run.avi"), "--n-cpi", "40")
    assert res.exit_code == 2
    assert "must end in .gif or .mp4" in res.output
    assert not (tmp_path / "run.avi").exists()
