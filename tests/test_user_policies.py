"""A user's policy everywhere a policy is accepted: Grid, run_grid on workers, sweep files and
``crnsim run --policy``, from the user's own module."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import crnsim
from crnsim.cli import app
from crnsim.errors import ConfigError
from crnsim.experiments import Grid, load_sweep, run_grid
from crnsim.policies import (
    UCB,
    AoI,
    AoII,
    DistRandom,
    KernelPolicy,
    Oracle,
    PolicyError,
    check_policy,
    compiled,
)
from crnsim.policies.registry import resolve
from tests.policies import user_policies

USER_MODULE = Path(user_policies.__file__)


@pytest.fixture(scope="module")
def mymod(tmp_path_factory: pytest.TempPathFactory):
    """The user's module ``mymod`` (tests/policies/user_policies.py) on sys.path and PYTHONPATH.

    One import for the whole file: its kernels are new functions at each import, and
    numba compiles the engine's loop for a user's kernels once per process and function
    (about 4 s each under load), so a fresh import per test cost a minute in all."""
    site = tmp_path_factory.mktemp("user")
    shutil.copy(USER_MODULE, site / "mymod.py")
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.syspath_prepend(str(site))
        path = os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        monkeypatch.setenv("PYTHONPATH", path)
        import mymod

        yield mymod
        sys.modules.pop("mymod", None)


def crnsim_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "crnsim", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, "COLUMNS": "80"},
        check=False,
    )


def grid(policies, runs=3, **kw) -> Grid:
    return Grid(
        crnsim.Scenario(n_cpi=200),
        [{"capacity": 2}, {"capacity": 4}],
        policies,
        runs=runs,
        seed=11,
        **kw,
    )


def test_specs_objects_classes_and_factories_in_one_grid(mymod) -> None:
    policies = [
        "ucb:c=2",
        UCB(c=0.5, reward="mean"),
        mymod.FirstAvailable,
        mymod.FirstAvailable(skip=2),
        "mymod:LeastPolled",
    ]
    table = run_grid(grid(policies), workers=1, progress=False)
    assert list(dict.fromkeys(table["policy"])) == [
        "ucb:c=2",
        "ucb:c=0.5,reward=mean",
        "mymod:FirstAvailable",
        "mymod:FirstAvailable:skip=2",
        "mymod:LeastPolled",
    ]
    row = table[(table.policy == "mymod:FirstAvailable:skip=2") & (table.capacity == 4)].iloc[1]
    sc = crnsim.Scenario(n_cpi=200, capacity=4)
    res = crnsim.simulate(sc, "mymod:FirstAvailable:skip=2", seed=int(row.seed))
    assert res.summary()["mean_error"] == row.mean_error


def test_state_never_passes_from_one_run_to_the_next(mymod) -> None:
    """One object without reset() serves every run: each run starts from a copy of it."""
    shared = mymod.LeastPolledNoReset()
    table = run_grid(grid([shared], runs=3), workers=1, progress=False)
    assert not hasattr(shared, "counts_")  # the grid's object itself never ran
    for _, row in table.iterrows():
        sc = crnsim.Scenario(n_cpi=200, capacity=int(row.capacity))
        fresh = crnsim.simulate(sc, mymod.LeastPolledNoReset(), seed=int(row.seed))
        assert fresh.summary()["mean_error"] == row.mean_error


def test_two_workers_run_a_user_class_as_one_does(mymod) -> None:
    g = grid([mymod.LeastPolled, mymod.FirstAvailable(skip=1), "random"], runs=4)
    serial = run_grid(g, workers=1, progress=False)
    parallel = run_grid(g, workers=2, progress=False, block_tasks=1)
    pd.testing.assert_frame_equal(serial, parallel)
    assert set(serial.policy) == {"mymod:LeastPolled", "mymod:FirstAvailable:skip=1", "random"}


def test_labels_and_the_resume_fingerprint(mymod) -> None:
    assert grid([mymod.FirstAvailable(skip=1)]).fingerprint() == (
        grid([mymod.FirstAvailable(skip=1)]).fingerprint()
    )
    assert grid([mymod.FirstAvailable(skip=1)]).fingerprint() != (
        grid([mymod.FirstAvailable(skip=2)]).fingerprint()
    )
    assert grid(["ucb"]).fingerprint() != grid([UCB]).fingerprint()  # a string or a class
    g = grid([mymod.LeastPolledNoReset(), mymod.LeastPolledNoReset()])
    with pytest.raises(ConfigError, match="'mymod:LeastPolledNoReset' is given twice"):
        g.validate()  # the same policy twice is refused (it used to run once, silently)
    a, b = mymod.LeastPolledNoReset(), mymod.LeastPolledNoReset()
    b.counts_ = [1]
    with pytest.raises(ConfigError, match="two different policies share the label"):
        grid([a, b]).validate()
    with pytest.raises(ConfigError, match="share the label 'ucb'"):
        grid(["ucb", UCB]).validate()


def test_a_policy_that_cannot_be_pickled_is_refused_before_any_work(tmp_path) -> None:
    g = grid([lambda: user_policies.FirstAvailable()], runs=2)
    assert len(run_grid(g, workers=1, progress=False)) == 4  # in this process: fine
    out = tmp_path / "o"
    with pytest.raises(ConfigError, match="cannot be pickled"):
        run_grid(g, workers=2, progress=False)
    with pytest.raises(ConfigError, match="cannot be pickled"):
        run_grid(g, workers=1, out=out, progress=False)  # the store's fingerprint
    assert not out.exists()


def test_a_bad_policy_in_a_grid_is_named() -> None:
    with pytest.raises(ConfigError, match="'ucb:c=-2'"):
        run_grid(grid(["aoi", "ucb:c=-2"]), workers=1, progress=False)
    with pytest.raises(ConfigError, match="has no select"):
        run_grid(grid([object()]), workers=1, progress=False)


@pytest.mark.slow
def test_a_sweep_file_with_a_user_policy_and_ucb_c_2(mymod, tmp_path: Path) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'runs = 2\nseed = 4\npolicies = ["mymod:FirstAvailable:skip=1", "ucb:c=2", "AoI"]\n'
        "[scenario]\nn_cpi = 150\n[grid]\ncapacity = [2, 5]\n"
    )
    g = load_sweep(sweep)
    assert g.policies == ["mymod:FirstAvailable:skip=1", "ucb:c=2", "AoI"]
    args = ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--workers", "2", "--no-figures"]
    res = crnsim_cli(*args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    runs = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert list(dict.fromkeys(runs.policy)) == ["mymod:FirstAvailable:skip=1", "ucb:c=2", "AoI"]
    pd.testing.assert_frame_equal(
        runs.reset_index(drop=True),
        run_grid(g, workers=1, progress=False)[list(runs.columns)],
    )


@pytest.mark.slow
def test_a_bad_policy_in_a_sweep_file_is_exit_2(tmp_path: Path) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text('runs = 1\npolicies = ["ucb:c=2", "nosuchmod:Policy"]\n')
    res = crnsim_cli("sweep", str(sweep), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert res.returncode == 2
    message = res.stderr.strip()
    assert "\n" not in message and "Traceback" not in message
    assert "field 'policies'" in message and "'nosuchmod:Policy'" in message
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_crnsim_run_with_a_policy_from_the_users_module(mymod, tmp_path: Path) -> None:
    out = tmp_path / "o"
    res = crnsim_cli(
        "run", "--policy", "mymod:FirstAvailable", "--n-cpi", "200", "--out", str(out), cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr
    assert "mymod:" in res.stdout  # the label, folded in its column at 80 columns
    meta = json.loads((out / "scenario.json").read_text())
    assert meta["policy"] == "mymod:FirstAvailable"
    expected = crnsim.simulate(crnsim.Scenario(n_cpi=200), mymod.FirstAvailable(), seed=0)
    assert meta["summary"]["mean_error"] == pytest.approx(expected.summary()["mean_error"])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--policy", "mymod:Nope"], "module mymod has no 'Nope'"),
        (["--policy", "ucb:c=2", "--exploration", "3"], "--exploration and the option 'c'"),
        (["--policy", "mymod:FirstAvailable", "--method", "coverage"], "--method applies only"),
        (["--policy", "aoi:coverage", "--reward", "mean"], "--reward applies only to policy"),
    ],
)
def test_crnsim_run_refuses_a_bad_policy(mymod, args, needle) -> None:
    res = CliRunner().invoke(app, ["run", "--n-cpi", "100", *args])
    assert res.exit_code == 2, res.output
    message = res.output.strip()
    assert needle in message and "\n" not in message


def test_the_option_sugar_of_crnsim_run(tmp_path: Path) -> None:
    from crnsim.cli import policy_from_options

    ucb = policy_from_options("UCB", reward="mean", exploration=2.0)
    assert ucb.name == "ucb:c=2,reward=mean"
    aoi = policy_from_options("aoi:coverage", age="incremented")
    assert aoi.name == "aoi:method=coverage,age=incremented"
    assert policy_from_options("aoi", method="additive").name == "aoi:method=additive"


# --- A user's compiled policy (numba kernels) -------------------------------------------------


def test_a_users_compiled_cycle_runs_compiled_and_equals_the_built_in(mymod) -> None:
    """Bit for bit the built-in round-robin's tables, through the compiled loop (the engine
    takes the user's kernels; it does not fall back to the Python driver)."""
    policy = mymod.CompiledCycle()
    assert compiled.runs_compiled(policy) and not callable(getattr(policy, "select", None))
    for capacity, seed in ((2, 0), (5, 3)):
        sc = crnsim.Scenario(n_cpi=300, capacity=capacity)
        mine, built_in = crnsim.simulate(sc, policy, seed), crnsim.simulate(sc, "round-robin", seed)
        for table in ("periods", "nodes", "errors"):
            pd.testing.assert_frame_equal(getattr(mine, table), getattr(built_in, table))
    k = compiled.kernels_of(policy, compiled.Setting(crnsim.Scenario(), 10))
    assert k is not None and k.select is mymod.cycle_select and k.run is None


def test_check_policy_runs_compiled_kernels_and_the_kernel_only_built_ins(mymod) -> None:
    for policy in (mymod.CompiledCycle(), Oracle(), DistRandom(), AoII(), resolve("ucb")):
        check_policy(policy)  # the distributed policies and the oracle have no select


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("repeat", "repeated nodes in update period 1"),
        ("beyond", "a node outside [0, 15) in update period 1"),
        ("many", "a count below 0 or above its width (5)"),
        ("few", "a count other than C = 5"),
    ],
)
def test_a_broken_compiled_selection_is_one_clear_error(mymod, kind, needle) -> None:
    with pytest.raises(RuntimeError, match=re.escape(needle)):
        crnsim.simulate(crnsim.Scenario(n_cpi=100), mymod.BrokenKernels(kind), seed=0)
    with pytest.raises(PolicyError, match="BrokenKernels"):
        check_policy(mymod.BrokenKernels(kind))


def test_kernels_that_do_not_compile_are_one_line_naming_the_cause(mymod) -> None:
    with pytest.raises(ConfigError) as info:
        crnsim.simulate(crnsim.Scenario(n_cpi=50), mymod.BrokenKernels("untyped"), seed=0)
    message = str(info.value)
    assert "\n" not in message and "\x1b" not in message
    assert "BrokenKernels's compiled kernels do not compile" in message
    assert "next_node" in message  # numba's own words on what is wrong


def test_check_policy_finds_a_state_kept_between_runs_and_c_above_m(mymod) -> None:
    with pytest.raises(PolicyError, match="must return a fresh state for each run"):
        check_policy(mymod.Leaky())
    sc = crnsim.Scenario(n_cpi=60, n_nodes=4, capacity=6)  # C > M: every node, each period
    assert all(
        list(s) == [0, 1, 2, 3]
        for s in crnsim.simulate(sc, mymod.CompiledCycle()).periods["selected"]
    )


def test_only_a_policy_that_uses_ground_truth_is_given_it(mymod) -> None:
    mymod.Peeks.seen.clear()
    crnsim.simulate(crnsim.Scenario(n_cpi=60), mymod.Peeks(), seed=0)
    peek = type("PeeksTruth", (mymod.Peeks,), {"uses_ground_truth": True})
    crnsim.simulate(crnsim.Scenario(n_cpi=60), peek(), seed=0)
    assert mymod.Peeks.seen[0] is None and mymod.Peeks.seen[1] is not None


def test_check_policy_finds_kernels_that_disagree_with_select(mymod) -> None:
    with pytest.raises(PolicyError, match=r"kernels and its select\(view, rng\) disagree"):
        check_policy(mymod.TwoFaced())


def test_who_runs_compiled_a_subclass_that_overrides_a_hook_runs_as_python(mymod) -> None:
    class Override(mymod.CompiledCycle):
        def select(self, view, rng):
            return np.arange(view.capacity)

    class Extends(mymod.CompiledCycle):
        def kernels(self, setting):
            return super().kernels(setting)

    assert not compiled.runs_compiled(Override()) and compiled.runs_compiled(Extends())

    class Learns(AoI):  # a built-in whose subclass adds a hook: its kernels would miss it
        def observe(self, reports):
            pass

    assert compiled.runs_compiled(AoI()) and not compiled.runs_compiled(Learns())
    res = crnsim.simulate(crnsim.Scenario(n_cpi=60, capacity=2), Override(), seed=0)
    assert all(list(s) == [0, 1] for s in res.periods["selected"])  # its select, not the cycle

    class Wrong(KernelPolicy):
        def kernels(self, setting):
            return (mymod.cycle_select, mymod.cycle_observe)

    with pytest.raises(ConfigError, match=r"must return crnsim\.policies\.compiled\.Kernels"):
        crnsim.simulate(crnsim.Scenario(n_cpi=60), Wrong(), seed=0)

    class Wide(mymod.CompiledCycle):
        def kernels(self, setting):
            return super().kernels(setting)._replace(width=setting.scenario.n_nodes)

    with pytest.raises(ConfigError, match=r"width 15 is not min\(C, M\) = 5"):
        crnsim.simulate(crnsim.Scenario(n_cpi=60), Wide(), seed=0)
    logs = type("Logs", (AoII,), {"observe": lambda self, reports: None})()
    with pytest.raises(ConfigError, match="overrides observe of a compiled policy"):
        crnsim.simulate(crnsim.Scenario(n_cpi=60), logs, seed=0)


@pytest.mark.slow  # a crnsim process and two workers, each compiling the user's kernels
def test_a_users_compiled_policy_from_the_cli_and_on_two_workers(mymod, tmp_path: Path) -> None:
    res = crnsim_cli("run", "--policy", "mymod:CompiledCycle", "--n-cpi", "200", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    g = grid(["mymod:CompiledCycle", "round-robin"], runs=2)
    serial = run_grid(g, workers=1, progress=False)
    parallel = run_grid(g, workers=2, progress=False, block_tasks=1)
    pd.testing.assert_frame_equal(serial, parallel)
    mine = serial[serial.policy == "mymod:CompiledCycle"].drop(columns="policy")
    built = serial[serial.policy == "round-robin"].drop(columns="policy")
    pd.testing.assert_frame_equal(mine.reset_index(drop=True), built.reset_index(drop=True))
