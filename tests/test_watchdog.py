"""The local pool leaves nothing running and never hangs: each worker is in its own process
group, ended whole at shutdown (a policy's children and grandchildren too); a worker that
makes no progress (no CPU) for STALL_SECONDS is killed and its block runs again; a block that
stalls twice stops the command with one line. A worker that computes is never a stall."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import crnsim
from crnsim.errors import ConfigError
from crnsim.experiments import Grid, run_grid
from crnsim.experiments import pool as pool_module
from crnsim.experiments.pool import StallWatch, close_pool, local_pool
from crnsim.policies import BasePolicy

#: The tests' process (a Stall never stops it).
_TESTS = os.getpid()


def alive(pid: int) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def wait_for(cond, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def quick_watch(monkeypatch: pytest.MonkeyPatch) -> None:
    """A watchdog that judges a stall after 2 s, looking every 0.2 s."""
    monkeypatch.setattr(pool_module, "STALL_SECONDS", 2.0)
    monkeypatch.setattr(pool_module, "WATCH_SECONDS", 0.2)
    monkeypatch.setattr(pool_module, "EXIT_SECONDS", 2.0)


# --- functions run in the workers (top level: they pickle by reference) ------------------


def _spawn_grandchild(pidfile: str) -> int:
    """Start a child that starts a grandchild, both sleeping; the grandchild's pid to a file."""
    code = (
        "import subprocess, time; p = subprocess.Popen(['sleep', '300']); "
        f"open({pidfile!r}, 'w').write(str(p.pid)); time.sleep(300)"
    )
    subprocess.Popen([sys.executable, "-c", code])
    assert wait_for(lambda: Path(pidfile).exists() and Path(pidfile).read_text())
    return os.getpid()


def _sleep(block) -> list[int]:
    time.sleep(300)  # waits, uses no CPU: a stall
    return [0]


def _compute(block) -> list[float]:
    t0, x = time.monotonic(), 0.0
    while time.monotonic() - t0 < 4.0:  # longer than STALL_SECONDS, all of it computing
        x += float(np.sqrt(x + 1.0))
    return [x]


class Stall(BasePolicy):
    """The first available nodes; stops its worker (SIGSTOP) on its first select if the file
    ``flag`` does not exist yet (``once``: creates it first), as a debugger or a
    forgotten Ctrl-Z would."""

    def __init__(self, flag: str = "", once: bool = True) -> None:
        self.flag = flag
        self.once = once

    def select(self, view, rng):
        if self.flag and not os.path.exists(self.flag):
            assert os.getpid() != _TESTS, "Stall ran in the tests' process"
            if self.once:
                Path(self.flag).touch()
            os.kill(os.getpid(), signal.SIGSTOP)
        order = np.argsort(~np.asarray(view.available, dtype=bool), kind="stable")
        return order[: view.capacity]


# --- process groups ------------------------------------------------------------------------


def test_a_policys_grandchildren_end_with_the_pool(tmp_path: Path) -> None:
    pidfile = tmp_path / "grandchild"
    pool = local_pool(1)
    try:
        worker = pool.submit(_spawn_grandchild, str(pidfile)).result(timeout=60)
        grandchild = int(pidfile.read_text())
        assert alive(grandchild) and os.getpgid(grandchild) == worker  # the worker's group
    finally:
        close_pool(pool, kill=False)
    assert wait_for(lambda: not alive(grandchild), timeout=10), "the grandchild survived"


def test_workers_lead_their_own_process_group() -> None:
    pool = local_pool(2)
    try:
        pids = {pool.submit(os.getpid).result(timeout=60) for _ in range(4)}
        assert all(os.getpgid(pid) == pid for pid in pids)
        assert os.getpgid(0) not in pids
    finally:
        close_pool(pool, kill=False)


# --- the stall watchdog ------------------------------------------------------------------


def run_watched(watch: StallWatch, fn, block, timeout: float = 60.0):
    """Submit ``block`` on a fresh pool watched by ``watch``; check until it is done."""
    pool = local_pool(1)
    watch.attach(pool)
    broken = True
    try:
        fut = watch.submit(fn, block, None)
        deadline = time.monotonic() + timeout
        while not fut.done():
            assert time.monotonic() < deadline, "never judged"
            time.sleep(watch.every)
            watch.check()
        out = fut.result()
        broken = False
        return out
    finally:
        close_pool(pool, kill=broken)


@pytest.mark.slow  # a pool of worker processes, stalled, stopped or killed for real
def test_a_worker_that_waits_is_killed_and_a_second_stall_is_one_line(quick_watch) -> None:
    watch = StallWatch()
    block = (SimpleNamespace(name="g000-r000001"),)
    t0 = time.monotonic()
    with pytest.raises(BrokenProcessPool):
        run_watched(watch, _sleep, block)
    assert time.monotonic() - t0 < 20
    assert "no progress for 2 s" in (watch.reason or "")
    with pytest.raises(ConfigError, match=r"^task g000-r000001 stalled twice: ") as err:
        run_watched(watch, _sleep, block)
    assert "\n" not in str(err.value) and "--resume" in str(err.value)


@pytest.mark.slow  # a pool of worker processes, stalled, stopped or killed for real
def test_a_worker_that_computes_is_never_a_stall(quick_watch) -> None:
    watch = StallWatch()
    assert run_watched(watch, _compute, (SimpleNamespace(name="t"),))[0] > 0
    assert watch.reason is None and not watch.stalls


def grid(policy) -> Grid:
    return Grid(crnsim.Scenario(n_cpi=200), [{"capacity": 2}, {"capacity": 4}], [policy],
                runs=3, seed=5)  # fmt: skip


METRICS = ["capacity", "run", "seed", "mean_error", "mean_age", "mean_peak_age"]


@pytest.mark.slow  # a pool of worker processes, stalled, stopped or killed for real
def test_a_stopped_worker_is_killed_and_its_block_runs_again(quick_watch, tmp_path, capfd):
    want = run_grid(grid(Stall()), workers=1, progress=False)  # never stops; compiles here
    flag = tmp_path / "stopped-once"
    got = run_grid(grid(Stall(flag=str(flag))), workers=2, progress=False)
    assert flag.exists()  # a worker was stopped
    assert "made no progress" in capfd.readouterr().err
    pd.testing.assert_frame_equal(
        got[METRICS].reset_index(drop=True), want[METRICS].reset_index(drop=True)
    )


@pytest.mark.slow  # a pool of worker processes, stalled, stopped or killed for real
def test_a_block_that_stalls_twice_stops_the_sweep_with_one_line(quick_watch, tmp_path):
    flag = tmp_path / "never-created"
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="stalled twice") as err:
        run_grid(grid(Stall(flag=str(flag), once=False)), workers=2, progress=False, block_tasks=1)
    assert "\n" not in str(err.value)
    assert time.monotonic() - t0 < 60
