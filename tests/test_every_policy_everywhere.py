"""Every built-in policy by name: the command line, a sweep file and the Python API."""

import numpy as np
import pytest
from typer.testing import CliRunner

import crnsim
from crnsim.cli import app
from crnsim.policies import available

BUILT_IN = [name for name in available() if not name.startswith(("oldest", "broken"))]


def test_the_registry_lists_every_policy_of_extensions_md():
    assert {"aoi", "aoi-journal", "ucb", "random", "round-robin", "full", "info-gain",
            "oracle", "dist-random", "aoii"} <= set(BUILT_IN)  # fmt: skip


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_policy_runs_from_the_command_line(name):
    res = CliRunner().invoke(app, ["run", "--policy", name, "--n-cpi", "200", "--seed", "1"])
    assert res.exit_code == 0, res.output
    words = res.output.split()  # headers may wrap over lines at 80 columns
    assert "GOSPA" in words and "error" in words and "missed" in words


def test_every_policy_runs_in_one_sweep_file(tmp_path):
    sweep = tmp_path / "all.toml"
    sweep.write_text(
        "runs = 2\nseed = 1\npolicies = [" + ", ".join(f'"{n}"' for n in BUILT_IN) + "]\n"
        "[scenario]\nn_cpi = 200\n[grid]\ncapacity = [2]\n"
    )
    out = tmp_path / "out"
    args = ["sweep", str(sweep), "--out", str(out), "--workers", "1", "--no-figures"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    import pandas as pd

    runs = pd.read_parquet(out / "runs.parquet")
    assert set(runs["policy"]) == set(BUILT_IN)
    assert runs["mean_gospa"].notna().all()


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_policy_runs_through_the_api_and_is_deterministic(name):
    sc = crnsim.Scenario(n_cpi=300, capacity=2)
    a = crnsim.simulate(sc, name, seed=4)
    b = crnsim.simulate(sc, name, seed=4)
    assert a.policy == name
    assert a.periods.equals(b.periods)
    assert np.isfinite(a.summary()["mean_gospa"])
