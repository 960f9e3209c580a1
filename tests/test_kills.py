"""Issue 13, interruptions: SIGTERM, SIGKILL of the main process, SIGKILL of a pool worker."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from crnsim.experiments import load_sweep, run_grid

# 30 nodes, 3000 CPIs, the Hungarian solver: a task takes ~0.3 s, so a signal lands
# mid-sweep (about 3 s of work in all on an idle machine).
SLOW = (
    'runs = 10\nseed = 3\npolicies = ["aoi:hungarian"]\n'
    "[scenario]\nn_cpi = 3000\nn_nodes = 30\n[grid]\ncapacity = [2, 5]\n"
)
COLS = ["capacity", "policy", "run", "seed", "mean_error", "mean_age", "mean_peak_age"]


def children(pid):
    """Pids of the live child processes of ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


def alive(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def wait_for(cond, timeout=60.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def start(tmp_path, *extra):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SLOW)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "crnsim", "sweep", str(sweep), "--out", str(out), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return proc, cmd, out, sweep


def stored(out):
    return len(list((out / ".store").glob("g*.parquet")))


def expected(sweep):
    return run_grid(load_sweep(sweep), workers=1, progress=False)[COLS]


@pytest.mark.slow
def test_sigterm_mid_sweep_leaves_no_tmp_and_resumes(tmp_path):
    proc, cmd, out, sweep = start(tmp_path, "--workers", "1")
    assert wait_for(lambda: stored(out) >= 2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.glob(".*stage"))
    assert not (out / "runs.parquet").exists()
    subprocess.run([*cmd, "--resume"], check=True, capture_output=True)
    got = pd.read_parquet(out / "runs.parquet")[COLS]
    pd.testing.assert_frame_equal(got, expected(sweep))


@pytest.mark.slow
def test_workers_die_with_a_killed_parent(tmp_path):
    proc, _, out, _ = start(tmp_path, "--workers", "2")
    assert wait_for(lambda: len(children(proc.pid)) >= 2 and stored(out) >= 1)
    workers = children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert wait_for(lambda: not any(alive(w) for w in workers), timeout=10), workers


@pytest.mark.slow
def test_a_killed_worker_loses_and_doubles_nothing(tmp_path):
    proc, _, out, sweep = start(tmp_path, "--workers", "2")
    assert wait_for(lambda: len(children(proc.pid)) >= 2 and stored(out) >= 1)
    os.kill(children(proc.pid)[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "a worker process died" in err
    got = pd.read_parquet(out / "runs.parquet")[COLS]
    pd.testing.assert_frame_equal(got, expected(sweep))


@pytest.mark.slow
def test_sigterm_mid_reproduce_keeps_the_older_results_whole(tmp_path):
    out = tmp_path / "p"
    base = [sys.executable, "-m", "crnsim", "reproduce", "--quick", "--out", str(out)]
    subprocess.run([*base, "--runs", "1", "--seed", "0", "--workers", "1"], check=True,
                   capture_output=True)  # fmt: skip
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    proc = subprocess.Popen([*base, "--seed", "1", "--force", "--workers", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    assert wait_for(lambda: stored(out) >= 3 or proc.poll() is not None)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=30)
    if proc.returncode == 0:
        pytest.skip("the reproduction finished before the signal")
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after.keys() - {".lock"} == before.keys() - {".lock"}
    assert all(after[k] == before[k] for k in before if k != ".lock")  # not one file of seed 1
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.glob(".*stage"))


@pytest.mark.slow
def test_two_sweeps_into_one_folder_never_mix(tmp_path):
    proc, _, out, sweep = start(tmp_path, "--workers", "1")
    other = tmp_path / "other.toml"
    other.write_text(SLOW.replace("seed = 3", "seed = 4"))
    assert wait_for(lambda: stored(out) >= 1)
    second = [sys.executable, "-m", "crnsim", "sweep", str(other), "--out", str(out)]
    during = 0
    for extra in ([], ["--resume"]):  # (--force under the lock: test_reliability.py)
        res = subprocess.run([*second, *extra], capture_output=True, text=True)
        assert res.returncode == 2, res.stderr  # refused, whether or not the first one ended
        # While the first sweep holds the folder, the lock refuses; once it has released it
        # (it may still be exiting), the finished results of another grid refuse.
        locked = "in use by another crnsim command" in res.stderr
        assert locked or "holds the results" in res.stderr or "different grid" in res.stderr, (
            res.stderr
        )
        during += locked
    assert during  # at least one attempt came while the first sweep ran
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet")[COLS], expected(sweep))
    res = subprocess.run([*second, "--resume"], capture_output=True, text=True)
    assert res.returncode == 2 and "different grid, seed or version" in res.stderr
