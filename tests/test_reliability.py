"""Issue 13: every bad input and faulty output path is a one-line error, nothing is lost or
mixed. The fault classes are listed in docs/reliability.md with the test of each."""

import errno
import json
import os
import stat
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.experiments import Grid, load_sweep, run_grid
from crnsim.io import results_folder
from crnsim.limits import estimate_bytes
from tests.cli_checks import cli, refused

runner = CliRunner()

SWEEP = (
    'runs = 2\nseed = 1\npolicies = ["aoi"]\n[scenario]\nn_cpi = 120\n[grid]\ncapacity = [2, 5]\n'
)


def small_grid(runs=2, seed=7):
    return Grid(Scenario(n_cpi=120), [{"capacity": 2}, {"capacity": 5}], ["aoi"], runs, seed)


# --- item 1: strict types, ranges, seeds, memory -------------------------------------------


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"n_nodes": True}, "n_nodes"),
        ({"n_nodes": "15"}, "n_nodes"),
        ({"n_nodes": 15.0}, "n_nodes"),
        ({"birth_rate": "0.1"}, "birth_rate"),
        ({"birth_rate": True}, "birth_rate"),
        ({"retire_on_exit": "yes"}, "retire_on_exit"),
        ({"retire_on_exit": 1}, "retire_on_exit"),
        ({"fusion": 3}, "fusion"),
    ],
)
def test_a_bool_is_not_an_int_and_a_string_is_not_a_number(kw, field):
    with pytest.raises(ConfigError, match=field) as info:
        Scenario(**kw)
    assert "\n" not in str(info.value) and "got" in str(info.value)


def test_numpy_scalars_are_the_numbers_they_hold():
    sc = Scenario(n_nodes=np.int64(7), birth_rate=np.float64(0.2), retire_on_exit=np.bool_(True))
    assert (sc.n_nodes, sc.birth_rate, sc.retire_on_exit) == (7, 0.2, True)
    assert type(sc.n_nodes) is int


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"n_nodes": 10**12}, "n_nodes"),
        ({"n_cpi": 10**12}, "n_cpi"),
        ({"birth_rate": 1e14}, "birth_rate"),
        ({"dt": 1e300}, "dt"),
        ({"speed_max": 1e300}, "speed_max"),
        ({"retire_prob": 1e-300}, "retire_prob"),
        ({"retire_prob": 1e-9, "birth_rate": 100.0}, "birth_rate"),
        ({"variance_shape": 1e-300}, "variance_shape"),
        ({"alpha": float("nan")}, "alpha"),
        ({"gamma": float("-inf")}, "gamma"),
        ({"region_size": 10**400}, "region_size"),
    ],
)
def test_values_that_cannot_run_are_refused_by_the_scenario(kw, field):
    with pytest.raises(ConfigError, match=field) as info:
        Scenario(**kw)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("seed", [None, -1, True, 2**64, 1.5, "3"])
def test_simulate_refuses_a_seed_that_is_not_an_integer_in_range(seed):
    with pytest.raises(ConfigError, match="seed"):
        crnsim.simulate(Scenario(n_cpi=50), seed=seed)


def test_the_largest_seed_runs():
    assert crnsim.simulate(Scenario(n_cpi=50), seed=2**64 - 1).seed == 2**64 - 1


@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_a_negative_seed_is_refused_before_any_work(command, tmp_path):
    out = tmp_path / "o"
    refused(cli(command, "--seed", "-1", "--out", out), "--seed")
    assert not out.exists()


def test_the_memory_estimate_is_an_upper_bound_of_the_measured_peak():
    import tracemalloc

    crnsim.simulate(Scenario(n_cpi=50), seed=0)  # imports and compilation out of the way
    for kw in ({}, {"n_nodes": 40, "birth_rate": 0.3}, {"update_prob": 1.0, "n_cpi": 3000}):
        sc = Scenario(**kw)
        tracemalloc.start()
        crnsim.simulate(sc, seed=1)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < estimate_bytes(sc) < 6 * peak, kw


def test_an_infeasible_scenario_is_refused_up_front_with_an_estimate(monkeypatch, tmp_path):
    # 200 nodes x 1,000 targets (the 5.4 GB case): traced, tens of GiB.
    big = Scenario(n_nodes=200, birth_rate=5.0)
    assert estimate_bytes(big) < 2**30 < 20 * 2**30 < estimate_bytes(big, trace=True)
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: 4 * 2**30)
    with pytest.raises(ConfigError, match=r"needs about .* GiB .*docs/reliability\.md"):
        crnsim.simulate(big, seed=0, trace=True)
    out = tmp_path / "o"
    cfg = _toml(tmp_path, "birth_rate = 5.0\n")
    refused(cli("run", "--nodes", "200", "--config", cfg, "--trace", "--out", out), "needs about")
    assert not out.exists()
    with pytest.raises(ConfigError, match="10000000 CPIs"):  # 10^7 CPIs: ~37 GiB of truth
        crnsim.simulate(Scenario(n_cpi=10**7), seed=0)
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: 2**20)
    with pytest.raises(ConfigError, match="needs about"):
        run_grid(small_grid(), workers=1, progress=False)


def _toml(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_mixed_types_in_a_grid_list_name_the_key(tmp_path):
    for values in ("[2, true]", '[2, "3"]', "[2, 3.0]"):
        sweep = _toml(tmp_path, f"runs = 1\n[grid]\ncapacity = {values}\n", "s.toml")
        with pytest.raises(ConfigError, match=r"grid\.capacity"):
            load_sweep(sweep)
    sweep = _toml(tmp_path, "runs = 1\n[grid]\nregion_size = [1000, 1500.5]\n", "s.toml")
    assert [p["region_size"] for p in load_sweep(sweep).points] == [1000.0, 1500.5]


def test_a_huge_grid_is_refused_at_once_with_its_size(tmp_path):
    values = "[" + ", ".join(str(0.01 * i) for i in range(1, 101)) + "]"
    keys = ["observe_prob", "turn_prob", "update_prob", "alpha", "beta", "gamma"]
    sweep = _toml(tmp_path, "runs = 1\n[grid]\n" + "".join(f"{k} = {values}\n" for k in keys))
    t0 = time.perf_counter()
    refused(cli("sweep", sweep, "--out", tmp_path / "o"), "1000000000000 points")
    assert time.perf_counter() - t0 < 5
    many = _toml(tmp_path, "runs = 60000\n[scenario]\nn_cpi = 10\n[grid]\ncapacity = [2, 5]\n")
    res = cli("sweep", many, "--out", tmp_path / "o")
    refused(res, "120000 simulations", "--yes")
    assert not (tmp_path / "o").exists()


def test_workers_above_the_cores_are_capped_with_a_note(tmp_path, capfd):
    got = run_grid(small_grid(), workers=64, progress=False)
    assert "crnsim: note: --workers 64" in capfd.readouterr().err
    pd.testing.assert_frame_equal(got, run_grid(small_grid(), workers=1, progress=False))


@pytest.mark.parametrize("value", ["inf", "nan", "1e300", "0", "-1"])
def test_block_seconds_out_of_range_is_refused_before_any_file(value, tmp_path):
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    refused(cli("sweep", sweep, "--out", tmp_path / "o", "--block-seconds", value), "--block")
    assert not (tmp_path / "o").exists()


# --- item 2: files read safely -----------------------------------------------------------


def test_config_files_that_are_not_regular_files_are_refused(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    afile = _toml(tmp_path, "n_cpi = 10\n", "a.toml")
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * 2**20 + "\n")
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    deep = _toml(tmp_path, "a = " + "[" * 5000 + "]" * 5000 + "\n", "deep.toml")
    cases = {
        fifo: "not a regular file",
        "/dev/zero": "not a regular file",
        "/dev/urandom": "not a regular file",
        loop: "symbolic links",
        tmp_path / ("x" * 300): "too long",
        afile / "inner.toml": "not a directory",
        tmp_path: "is a directory",
        tmp_path / "missing.toml": "no such file",
        big: "too large",
        binary: "not UTF-8",
        deep: "malformed TOML",
    }
    for path, reason in cases.items():
        t0 = time.perf_counter()
        refused(cli("run", "--config", path, "--n-cpi", "50"), reason)
        refused(cli("sweep", path), reason)
        assert time.perf_counter() - t0 < 5, path  # a FIFO does not hang


# --- item 3: output paths ------------------------------------------------------------------


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail a test if a simulation starts: output checks come before any work."""

    def boom(*args, **kwargs):
        raise AssertionError("the run started before --out was checked")

    monkeypatch.setattr("crnsim.simulation.simulate", boom)
    monkeypatch.setattr("crnsim.experiments.runner.run_task", boom)


@pytest.mark.parametrize(
    "where", ["file", "through-file", "/proc/crnsim-x", "/sys/crnsim-x", "/dev/null", "user"]
)
def test_a_bad_out_is_refused_before_the_run(where, tmp_path, no_simulation):
    afile = tmp_path / "f"
    afile.write_text("mine")
    user = tmp_path / "u"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    out = {"file": afile, "through-file": afile / "o", "user": user}.get(where, where)
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    for args in (("run", "--n-cpi", "50"), ("sweep", sweep), ("reproduce", "--quick")):
        for force in ((), ("--force",)):
            refused(cli(*args, "--out", out, *force), "--out")
    assert afile.read_text() == "mine" and (user / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "s.toml", "u"]


def test_a_read_only_file_system_is_refused_before_the_run(tmp_path, monkeypatch, no_simulation):
    real = os.statvfs

    class ReadOnly:
        def __init__(self, path):
            self.f_flag = real(path).f_flag | os.ST_RDONLY

    monkeypatch.setattr(os, "statvfs", ReadOnly)
    refused(cli("run", "--n-cpi", "50", "--out", tmp_path / "o"), "read-only file system")


def test_a_users_folder_named_like_a_result_is_never_deleted(tmp_path):
    out = tmp_path / "o"
    (out / "periods.parquet").mkdir(parents=True)
    (out / "periods.parquet" / "data.csv").write_text("mine")
    for force in ((), ("--force",)):
        refused(cli("run", "--n-cpi", "50", "--out", out, *force), "did not write")
    assert (out / "periods.parquet" / "data.csv").read_text() == "mine"


def test_a_run_over_results_refuses_or_replaces_them_whole(tmp_path):
    out = tmp_path / "o"
    assert cli("run", "--n-cpi", "60", "--seed", "1", "--trace", "--out", out).exit_code == 0
    assert (out / "truth.parquet").exists()
    refused(cli("run", "--n-cpi", "60", "--seed", "2", "--out", out), "--force")
    assert json.loads((out / "scenario.json").read_text())["seed"] == 1
    res = cli("run", "--n-cpi", "60", "--seed", "2", "--out", out, "--force")
    assert res.exit_code == 0, res.output
    assert json.loads((out / "scenario.json").read_text())["seed"] == 2
    assert not (out / "truth.parquet").exists()  # the old traced files went with the old run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no staging left
    (out / "mine.txt").write_text("mine")  # a file crnsim did not write blocks --force
    refused(cli("run", "--n-cpi", "60", "--out", out, "--force"), "mine.txt")


def test_a_full_disk_is_one_line_and_leaves_the_old_results(tmp_path, monkeypatch):
    out = tmp_path / "o"
    assert cli("run", "--n-cpi", "60", "--seed", "1", "--out", out).exit_code == 0
    before = sorted(p.name for p in out.iterdir())

    def full(df, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr("crnsim.io.write_parquet", full)
    refused(cli("run", "--n-cpi", "60", "--seed", "2", "--out", out, "--force"), "no space left")
    assert sorted(p.name for p in out.iterdir()) == before
    assert json.loads((out / "scenario.json").read_text())["seed"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_a_failed_first_run_leaves_nothing(tmp_path, monkeypatch):
    def full(df, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr("crnsim.io.write_parquet", full)
    refused(cli("run", "--n-cpi", "60", "--out", tmp_path / "o"), "no space left")
    assert list(tmp_path.iterdir()) == []


def test_files_follow_the_umask(tmp_path):
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    old = os.umask(0o027)
    try:
        assert cli("run", "--n-cpi", "60", "--out", tmp_path / "o").exit_code == 0
        assert cli("sweep", sweep, "--out", tmp_path / "s", "--workers", "1").exit_code == 0
    finally:
        os.umask(old)
    for folder in ("o", "s"):
        assert stat.S_IMODE((tmp_path / folder).stat().st_mode) == 0o750
    for name in ("o/periods.parquet", "o/scenario.json", "s/runs.parquet", "s/ecdf.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640, name


# --- item 4: the store -----------------------------------------------------------------------


def test_a_second_command_on_a_locked_folder_is_refused(tmp_path):
    out = tmp_path / "o"
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom crnsim.io import results_folder\n"
         f"with results_folder({str(out)!r}):\n    print('held', flush=True)\n"
         "    time.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        refused(cli("sweep", sweep, "--out", out, "--workers", "1"), "in use by another")
        refused(cli("sweep", sweep, "--out", out, "--resume"), "in use by another")
        refused(cli("run", "--n-cpi", "50", "--out", out, "--force"), "in use by another")
    finally:
        holder.kill()
        holder.wait()
    assert sorted(p.name for p in out.iterdir()) == [".crnsim.json", ".lock"]


def test_a_task_file_of_another_seed_is_refused_on_resume(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run_grid(small_grid(seed=7), out=a, workers=1, progress=False)
    run_grid(small_grid(seed=8), out=b, workers=1, progress=False)
    # The grid files agree but one task file was written by another seed: never mixed.
    victim = sorted((a / ".store").glob("g*.parquet"))[0]
    victim.write_bytes((b / ".store" / victim.name).read_bytes())
    with pytest.raises(ConfigError, match="another grid or seed"):
        run_grid(small_grid(seed=7), out=a, workers=1, progress=False, resume=True)


def test_a_resume_across_versions_is_refused(tmp_path, monkeypatch):
    run_grid(small_grid(runs=1), out=tmp_path, workers=1, progress=False)
    monkeypatch.setattr("crnsim.experiments.grid.__version__", "9.9.9")
    with pytest.raises(ConfigError, match="different grid, seed or version"):
        run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True)
    monkeypatch.undo()
    monkeypatch.setattr(np, "__version__", "1.0.0")
    with pytest.raises(ConfigError, match="different grid, seed or version"):
        run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True)
    # An edited crnsim that keeps its version number is another version too: its results
    # may differ (the source hash counts, as it keys the compiled code).
    monkeypatch.undo()
    monkeypatch.setattr("crnsim.experiments.grid.source_digest", lambda: "0" * 16)
    with pytest.raises(ConfigError, match="different grid, seed or version"):
        run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True)


def test_a_damaged_task_file_is_computed_again(tmp_path):
    full = run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    files = sorted((tmp_path / ".store").glob("g*.parquet"))
    files[0].write_bytes(files[0].read_bytes()[:100])  # cut short
    files[1].write_bytes(b"garbage")
    (tmp_path / ".store" / ".g000-r000001.parquet.abc.tmp").write_bytes(b"half")
    again = []
    got = run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True,
                   on_result=lambda task, _: again.append(task.name))  # fmt: skip
    assert sorted(again) == sorted(f.stem for f in files[:2])
    pd.testing.assert_frame_equal(got, full)
    assert not list((tmp_path / ".store").glob(".*.tmp"))


def test_a_missing_or_corrupt_grid_json_is_an_error_not_a_restart(tmp_path):
    run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    meta = tmp_path / ".store" / "grid.json"
    meta.write_text("{not json")
    with pytest.raises(ConfigError, match=r"grid\.json: damaged"):
        run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True)
    meta.unlink()
    with pytest.raises(ConfigError, match=r"grid\.json: missing"):
        run_grid(small_grid(), out=tmp_path, workers=1, progress=False, resume=True)
    assert len(list((tmp_path / ".store").glob("g*.parquet"))) == 2  # nothing discarded


@pytest.mark.slow
def test_a_sweep_over_results_needs_resume_or_force(tmp_path):
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    out = tmp_path / "o"
    assert cli("sweep", sweep, "--out", out, "--workers", "1").exit_code == 0
    refused(cli("sweep", sweep, "--out", out, "--workers", "1"), "--resume", "--force")
    for extra in ("--resume", "--force"):
        res = cli("sweep", sweep, "--out", out, "--workers", "1", extra)
        assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "s.toml"]


def test_the_progress_bar_counts_simulations(tmp_path, monkeypatch):
    from crnsim.experiments import runner as r

    totals, steps = [], []
    monkeypatch.setattr(r.Progress, "advance", lambda self, n=1: steps.append(n))
    orig = r.Progress.__enter__
    monkeypatch.setattr(r.Progress, "__enter__", lambda self: totals.append(self) or orig(self))
    grid = Grid(Scenario(n_cpi=80), [{"capacity": 2}, {"capacity": 5}], ["aoi", "random"], 3)
    run_grid(grid, workers=1, progress=False)
    assert totals[0].total == sum(steps) == 12 == grid.n_simulations
    assert "simulations" in totals[0].description


def test_results_folder_is_reentrant_only_once(tmp_path):
    with (
        results_folder(tmp_path / "o"),
        pytest.raises(ConfigError, match="in use"),
        results_folder(tmp_path / "o"),
    ):
        pass


# --- item 9: the reliability page ------------------------------------------------------------

DOC = __import__("pathlib").Path(__file__).parents[1] / "docs" / "reliability.md"


def _num(x):
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:g}"
    m, e = f"{x:e}".split("e")
    return f"{m.rstrip('0').rstrip('.')}e{int(e)}"


def test_the_reliability_page_gives_every_fields_declared_range():
    from typing import get_args

    text = DOC.read_text()
    for name, info in Scenario.fields().items():
        lo = hi = None
        lb = rb = ""
        for m in info.metadata:
            if getattr(m, "ge", None) is not None:
                lo, lb = m.ge, "["
            if getattr(m, "gt", None) is not None:
                lo, lb = m.gt, "("
            if getattr(m, "le", None) is not None:
                hi, rb = m.le, "]"
        ann = info.annotation
        if ann in (int, float):
            row = f"| `{name}` | {ann.__name__} | {lb}{_num(lo)}, {_num(hi)}{rb} |"
        elif ann is bool:
            row = f"| `{name}` | bool | true or false |"
        else:
            row = f"| `{name}` | string | " + " or ".join(f"`{a}`" for a in get_args(ann))
        assert row in text, row


def test_every_test_the_reliability_page_names_exists():
    import re

    text = DOC.read_text()
    tests = DOC.parents[1] / "tests"
    source = "".join(p.read_text() for p in tests.rglob("test_*.py"))  # subfolders too
    named = set(re.findall(r"`(?:tests/\w+\.py::)?(test_\w+)`", text))
    assert len(named) > 25
    for name in named:
        assert f"def {name}(" in source, name


def test_run_and_sweep_results_replace_each_other_only_with_force(tmp_path):
    out = tmp_path / "o"
    sweep = _toml(tmp_path, SWEEP, "s.toml")
    assert cli("run", "--n-cpi", "60", "--out", out).exit_code == 0
    refused(cli("sweep", sweep, "--out", out, "--resume"), "--resume cannot continue")
    assert cli("sweep", sweep, "--out", out, "--force", "--workers", "1").exit_code == 0
    assert (out / ".store").is_dir() and not (out / "periods.parquet").exists()
    assert cli("run", "--n-cpi", "60", "--out", out, "--force").exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".crnsim.json", ".lock", "errors.parquet", "nodes.parquet", "peaks.parquet",
         "periods.parquet", "scenario.json", "tracks.parquet"]
    )  # fmt: skip
