import os
import re
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from typer.testing import CliRunner

import crnsim
from crnsim.cli import app
from crnsim.errors import ConfigError
from crnsim.experiments import Grid, load_sweep, make_tasks, run_grid
from crnsim.experiments import dask as crn_dask

runner = CliRunner()

#: Why a test skips on a core install (the suite also runs without the extra, in CI).
NEEDS_DASK = "needs the extra crnsim[distributed] (dask.distributed is not installed)"


def small_grid(runs=4, n_cpi=250):
    return Grid(
        crnsim.Scenario(n_cpi=n_cpi),
        [{"capacity": 2}, {"capacity": 5}],
        ["aoi", "random"],
        runs=runs,
        seed=7,
    )


def local_cluster(n_workers=2):
    distributed = pytest.importorskip("distributed", reason=NEEDS_DASK)
    return distributed.LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0"
    )


@pytest.fixture(scope="module")
def scheduler():
    """The address of a LocalCluster of 2 worker processes, shared by this module's tests."""
    with local_cluster(2) as cluster:
        yield cluster.scheduler_address


def test_local_backend_imports_no_dask():
    code = (
        "import sys; import crnsim.cli, crnsim.experiments, crnsim.experiments.sweep; "
        "import crnsim.paper.reproduce; "
        "assert not {'dask', 'distributed'} & set(sys.modules), 'dask imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_dask_without_the_extra_is_a_config_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed → ImportError
    with pytest.raises(ConfigError, match=r"pip install 'crnsim\[distributed\]'"):
        run_grid(small_grid(), backend="dask", out=tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()
    local = run_grid(small_grid(runs=2), workers=2, progress=False)  # needs no dask
    assert len(local) == 8


@pytest.mark.slow
def test_dask_local_cluster_of_2_equals_1_local_worker():
    pytest.importorskip("distributed", reason=NEEDS_DASK)
    serial = run_grid(small_grid(), workers=1, progress=False)
    dask2 = run_grid(small_grid(), backend="dask", workers=2, progress=False)
    pd.testing.assert_frame_equal(serial, dask2)


@pytest.mark.slow
def test_a_scheduler_fills_the_store_that_resume_reads(scheduler, tmp_path, monkeypatch):
    from crnsim.experiments import runner as experiments

    advanced = []
    monkeypatch.setattr(experiments.Progress, "advance", lambda self, n=1: advanced.append(n))
    seen = []
    got = run_grid(
        small_grid(runs=6),
        scheduler=scheduler,
        out=tmp_path,
        on_result=lambda task, _: seen.append(task.name),
    )
    names = sorted(t.name for t in make_tasks(small_grid(runs=6)))
    assert sorted(seen) == names  # each task once
    assert sum(advanced) == small_grid(runs=6).n_simulations  # it counts simulations
    assert sorted(p.stem for p in (tmp_path / ".store").glob("g*.parquet")) == names
    again = []
    resumed = run_grid(
        small_grid(runs=6),
        out=tmp_path,
        resume=True,
        workers=1,
        progress=False,
        on_result=lambda task, _: again.append(task),
    )
    assert again == []  # every task came from the store
    expected = run_grid(small_grid(runs=6), workers=1, progress=False)
    pd.testing.assert_frame_equal(got, expected)
    pd.testing.assert_frame_equal(resumed, expected)


@pytest.mark.slow
def test_cli_sweep_on_a_scheduler_writes_the_local_table(scheduler, tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'runs = 3\nseed = 5\npolicies = ["aoi", "ucb"]\n[scenario]\nn_cpi = 200\n'
        "[grid]\ncapacity = [2, 5]\n"
    )
    on_dask = ["sweep", str(sweep), "--out", str(tmp_path / "d"), "--scheduler", scheduler]
    res = runner.invoke(app, [*on_dask, "--no-figures"])
    assert res.exit_code == 0, res.output
    local = ["sweep", str(sweep), "--out", str(tmp_path / "l"), "--workers", "1", "--no-figures"]
    res = runner.invoke(app, local)
    assert res.exit_code == 0, res.output
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "d" / "runs.parquet"),
        pd.read_parquet(tmp_path / "l" / "runs.parquet"),
    )


def test_an_unreachable_scheduler_is_one_line_exit_2(monkeypatch, tmp_path):
    pytest.importorskip("distributed", reason=NEEDS_DASK)
    monkeypatch.setattr(crn_dask, "CONNECT_TIMEOUT", 1.0)
    sweep = tmp_path / "s.toml"
    sweep.write_text("runs = 1\n[scenario]\nn_cpi = 100\n")
    out = tmp_path / "o"
    for address in ("tcp://127.0.0.1:1", "nonsense"):
        res = runner.invoke(app, ["sweep", str(sweep), "--out", str(out), "--scheduler", address])
        assert res.exit_code == 2, res.output
        message = res.output.strip()
        assert "\n" not in message and "Traceback" not in message
        assert message.startswith(f"crnsim: error: --scheduler {address}: ")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--backend", "spark"], "--backend must be one of local, dask"),
        (["--backend", "local", "--scheduler", "tcp://h:1"], "--scheduler needs --backend dask"),
        (["--scheduler", "tcp://h:1", "--workers", "2"], "--workers starts a local cluster"),
        (["--backend", "dask", "--workers", "0"], "--workers must be an integer of at least 1"),
        (["--block-seconds", "0"], "--block-seconds must be a number in"),
    ],
)
def test_contradictory_backend_options_exit_2(tmp_path, args, needle):
    sweep = tmp_path / "s.toml"
    sweep.write_text("runs = 1\n[scenario]\nn_cpi = 100\n")
    for command in (["sweep", str(sweep)], ["reproduce", "--quick"]):
        res = runner.invoke(app, [*command, "--out", str(tmp_path / "o"), *args])
        assert res.exit_code == 2, res.output
        assert needle in res.output
    assert not (tmp_path / "o").exists()


class FakeClient:
    def __init__(self, answers):
        self.answers = answers

    def run(self, function, on_error="raise"):
        assert on_error == "return"
        return self.answers


def test_workers_with_other_versions_are_refused():
    here = crn_dask.worker_versions()
    crn_dask.check_workers(FakeClient({"tcp://a:1": here, "tcp://b:1": here}), "tcp://s:1")
    old = {**here, "crnsim": "0.0.1"}
    with pytest.raises(ConfigError, match=r"worker tcp://b:1 has crnsim 0\.0\.1"):
        crn_dask.check_workers(FakeClient({"tcp://a:1": here, "tcp://b:1": old}), "tcp://s:1")
    edited = {**here, "crnsim source": "0" * 16}  # the same version number, other code
    version = re.escape(crnsim.__version__)
    with pytest.raises(
        ConfigError, match=rf"worker tcp://a:1 has crnsim {version}, crnsim source 0{{16}}"
    ):
        crn_dask.check_workers(FakeClient({"tcp://a:1": edited}), "tcp://s:1")
    missing = ModuleNotFoundError("No module named 'crnsim'")
    with pytest.raises(ConfigError, match="worker tcp://a:1 cannot run crnsim"):
        crn_dask.check_workers(FakeClient({"tcp://a:1": missing}), "tcp://s:1")


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_no_run_and_counts_none_twice(tmp_path):
    distributed = pytest.importorskip("distributed", reason=NEEDS_DASK)
    grid = small_grid(runs=60, n_cpi=1500)  # 60 tasks of 4 fusion-center runs each
    names = sorted(t.name for t in make_tasks(grid))
    seen: list[str] = []
    killed: dict[str, object] = {}
    with (
        local_cluster(2) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):

        def kill_a_busy_worker(task, _table):
            seen.append(task.name)
            if len(seen) < 3 or killed:
                return
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                busy = {w: keys for w, keys in client.processing().items() if keys}
                if busy:
                    break
                time.sleep(0.01)
            victim = sorted(busy)[0]
            pid = client.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            killed.update(worker=victim, in_flight=list(busy[victim]), after=len(seen))

        table = run_grid(
            grid,
            scheduler=cluster.scheduler_address,
            out=tmp_path,
            progress=False,
            on_result=kill_a_busy_worker,
        )
        assert killed["worker"] not in client.nthreads()  # it died; the nanny started another
    assert killed["in_flight"] and killed["after"] < len(names)  # it died with work to do
    assert sorted(seen) == names  # every task reported, none twice
    assert sorted(p.stem for p in (tmp_path / ".store").glob("g*.parquet")) == names
    uninterrupted = run_grid(grid, workers=2, progress=False)
    pd.testing.assert_frame_equal(table, uninterrupted)


@pytest.mark.slow  # a Dask cluster of worker processes
def test_sweep_file_and_grid_agree_on_the_dask_backend(tmp_path, scheduler):
    sweep = tmp_path / "s.toml"
    sweep.write_text("runs = 2\nseed = 1\n[scenario]\nn_cpi = 150\n[grid]\nn_nodes = [6, 8]\n")
    grid = load_sweep(sweep)  # two networks: tasks of different groups
    got = run_grid(grid, scheduler=scheduler, progress=False, block_tasks=3)
    pd.testing.assert_frame_equal(got, run_grid(grid, workers=1, progress=False))


@pytest.mark.slow  # a Dask cluster of worker processes
def test_user_policies_run_on_dask_workers_as_locally(scheduler):
    from tests.policies import user_policies

    grid = Grid(
        crnsim.Scenario(n_cpi=150),
        [{"capacity": 3}],
        [user_policies.LeastPolled, user_policies.FirstAvailable(skip=1), "ucb:c=2"],
        runs=3,
        seed=2,
    )
    got = run_grid(grid, scheduler=scheduler, progress=False, block_tasks=1)
    pd.testing.assert_frame_equal(got, run_grid(grid, workers=1, progress=False))
    assert list(dict.fromkeys(got.policy)) == [
        "tests.policies.user_policies:LeastPolled",
        "tests.policies.user_policies:FirstAvailable:skip=1",
        "ucb:c=2",
    ]
