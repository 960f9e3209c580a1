import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pandas as pd
import pytest

import crnsim
from crnsim.errors import ConfigError
from crnsim.experiments import (
    Grid,
    block_size,
    load_sweep,
    make_blocks,
    make_tasks,
    run_block,
    run_grid,
    run_seed,
    run_task,
)


def small_grid(runs=3):
    return Grid(
        crnsim.Scenario(n_cpi=250),
        [{"capacity": 2}, {"capacity": 5}],
        ["aoi", "random"],
        runs=runs,
        seed=7,
    )


def test_rows_reproduce_simulate_exactly():
    df = run_grid(small_grid(), workers=1, progress=False)
    assert len(df) == 12
    row = df[(df.capacity == 5) & (df.policy == "random") & (df.run == 2)].iloc[0]
    r = crnsim.simulate(crnsim.Scenario(n_cpi=250, capacity=5), "random", seed=int(row.seed))
    assert r.summary()["mean_error"] == row.mean_error
    assert row.seed == run_seed(7, 2)


def test_one_network_per_run_when_only_fc_fields_vary():
    tasks = make_tasks(small_grid(runs=2))
    assert len(tasks) == 2 and len(tasks[0].members) == 4


def test_a_grid_builds_each_points_scenario_and_network_once(monkeypatch):
    from crnsim.experiments import grid as grid_module
    from crnsim.experiments.runner import check_grid_memory

    grid = small_grid()
    built, keyed = [], []
    replace, network_key = crnsim.Scenario.replace, grid_module.network_key
    monkeypatch.setattr(
        crnsim.Scenario, "replace", lambda self, **kw: built.append(kw) or replace(self, **kw)
    )
    monkeypatch.setattr(
        grid_module, "network_key", lambda sc: keyed.append(sc.capacity) or network_key(sc)
    )
    for _ in range(2):  # as a run does: validate, make the tasks, check the memory, twice
        grid.validate()
        assert len(make_tasks(grid)) == 3  # one network, three runs
        check_grid_memory(grid, 1)
    assert built == [{"capacity": 2}, {"capacity": 5}] and keyed == [2, 5]
    assert grid.scenario(1) is grid.scenario(1)
    grid.points[1]["capacity"] = 4  # a point changed in place is built anew
    assert grid.scenario(1).capacity == 4 and len(built) == 3
    grid.points[1]["capacity"] = 4.0  # equal, but another value (of the wrong type)
    with pytest.raises(ConfigError, match="capacity"):
        grid.scenario(1)


def test_workers_and_executors_do_not_change_results(tmp_path):
    serial = run_grid(small_grid(), workers=1, progress=False)
    procs = run_grid(small_grid(), workers=2, progress=False)
    with ThreadPoolExecutor(2) as pool:
        threads = run_grid(small_grid(), executor=pool, progress=False, out=tmp_path)
    pd.testing.assert_frame_equal(serial, procs)
    pd.testing.assert_frame_equal(serial, threads)


def test_block_size_aims_at_block_seconds_and_keeps_every_worker_busy():
    assert block_size(0.5, n_tasks=1000, n_workers=2) == 4  # 2 s of work
    assert block_size(0.5, n_tasks=1000, n_workers=2, block_seconds=10) == 20
    assert block_size(0.5, n_tasks=16, n_workers=2) == 2  # still 4 blocks per worker
    assert block_size(5.0, n_tasks=1000, n_workers=2) == 1  # a task longer than a block
    assert block_size(0.0, n_tasks=3, n_workers=8) == 1


def test_blocks_are_consecutive_tasks_and_run_like_tasks():
    tasks = make_tasks(small_grid(runs=5))
    blocks = make_blocks(tasks, 2)
    assert [len(b) for b in blocks] == [2, 2, 1]
    assert [t for b in blocks for t in b] == tasks
    for got, want in zip(run_block(blocks[0]), map(run_task, blocks[0]), strict=True):
        pd.testing.assert_frame_equal(got, want)


class CountingPool(ThreadPoolExecutor):
    def __init__(self, n):
        super().__init__(n)
        self.sent = []

    def submit(self, fn, /, *args, **kwargs):
        self.sent.append((fn.__name__, len(args[0])))
        return super().submit(fn, *args, **kwargs)


def test_the_first_tasks_are_timed_and_the_rest_go_in_blocks():
    grid = small_grid(runs=12)
    with CountingPool(2) as pool:
        got = run_grid(grid, executor=pool, workers=2, progress=False)
    assert pool.sent[:2] == [("_timed_block", 2), ("_timed_block", 2)]
    assert {name for name, _ in pool.sent[2:]} == {"run_block"}
    assert sum(n for _, n in pool.sent) == 12 and len(pool.sent) < 12
    pd.testing.assert_frame_equal(got, run_grid(grid, workers=1, progress=False))


def test_tasks_are_made_lazily_and_index_like_a_list():
    grid = small_grid(runs=3)
    tasks = make_tasks(grid)
    listed = list(tasks)
    assert len(tasks) == len(listed) == 3 * len(tasks.groups)
    assert [tasks[k] for k in range(len(tasks))] == listed == tasks
    assert tasks[-1] == listed[-1] and tasks[1:4] == listed[1:4]
    assert [t.run for t in listed] == sorted(t.run for t in listed)  # run-major
    assert {t.seed for t in listed if t.run == 2} == {run_seed(grid.seed, 2)}
    with pytest.raises(IndexError):
        tasks[len(tasks)]
    # Ten million runs cost the groups, not ten million tasks.
    big = make_tasks(small_grid(runs=10_000_000))
    assert len(big) == 10_000_000 * len(big.groups)
    assert big[len(big) - 1].run == 9_999_999


class InFlightPool(ThreadPoolExecutor):
    """Counts the blocks sent but not finished, at their most."""

    def __init__(self, n):
        super().__init__(n)
        self.waiting = self.most = 0

    def submit(self, fn, /, *args, **kwargs):
        self.waiting += 1
        self.most = max(self.most, self.waiting)
        fut = super().submit(fn, *args, **kwargs)
        fut.add_done_callback(lambda _: setattr(self, "waiting", self.waiting - 1))
        return fut


def test_blocks_go_out_as_others_come_back():
    from crnsim.experiments.runner import AHEAD_PER_WORKER

    grid = small_grid(runs=12)
    with InFlightPool(2) as pool:
        got = run_grid(grid, executor=pool, workers=2, block_tasks=1, progress=False)
    assert pool.most <= AHEAD_PER_WORKER * 2 < len(make_tasks(grid))
    pd.testing.assert_frame_equal(got, run_grid(grid, workers=1, progress=False))


def test_block_sizes_do_not_change_results():
    serial = run_grid(small_grid(), workers=1, progress=False)
    for size in (1, 2, 5):
        blocked = run_grid(small_grid(), workers=2, block_tasks=size, progress=False)
        pd.testing.assert_frame_equal(serial, blocked)


def test_resume_skips_finished_tasks_and_gives_the_same_table(tmp_path):
    full = run_grid(small_grid(), out=tmp_path / "a", workers=1, progress=False)
    calls = []
    run_grid(small_grid(runs=1), out=tmp_path / "b", workers=1, progress=False)
    resumed = run_grid(
        small_grid(),
        out=tmp_path / "b",
        workers=1,
        progress=False,
        resume=True,
        on_result=lambda task, _: calls.append(task.run),
    )
    assert sorted(calls) == [1, 2]  # run 0 was stored; a different grid fingerprint...
    pd.testing.assert_frame_equal(full, resumed)


def test_resume_refuses_a_different_grid(tmp_path):
    run_grid(small_grid(runs=1), out=tmp_path, workers=1, progress=False)
    other = Grid(crnsim.Scenario(n_cpi=99), [{"capacity": 2}], ["aoi"], runs=1)
    with pytest.raises(ConfigError, match="different grid"):
        run_grid(other, out=tmp_path, workers=1, progress=False, resume=True)


@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_table(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        # Solvers that run the Python fusion center, so that a task takes ~0.25 s and the
        # kill lands mid-sweep (compiled tasks take ~0.05 s, close to the polling step).
        'runs = 12\nseed = 3\npolicies = ["aoi:hungarian", "aoi:additive"]\n'
        "[scenario]\nn_cpi = 1500\n"
        "[grid]\ncapacity = [2, 5]\n"
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "crnsim", "sweep", str(sweep), "--out", str(out), "--workers", "1",
           "--no-figures"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = out / ".store"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(store.glob("g*.parquet"))) < 3:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(store.glob("g*.parquet")))
    assert 3 <= done < 12
    assert not list(store.glob(".*.tmp"))  # nothing half-written survives as a result
    subprocess.run([*cmd, "--resume"], check=True, capture_output=True)
    uninterrupted = run_grid(load_sweep(sweep), workers=1, progress=False)
    got = pd.read_parquet(out / "runs.parquet")
    cols = ["capacity", "policy", "run", "seed", "mean_error", "mean_age", "mean_peak_age"]
    pd.testing.assert_frame_equal(got[cols], uninterrupted[cols])
