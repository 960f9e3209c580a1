"""A store that knows its contents: each task file carries a hash of its contents and the
identity of its rows; a user's policy's source is part of the grid's fingerprint. A damaged
file is computed again with a one-line note, never used; an edited policy is never resumed
into."""

import json
import sys

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from crnsim import ConfigError, Scenario
from crnsim.experiments import Grid, run_grid
from crnsim.experiments.grid import make_tasks
from crnsim.experiments.store import META_KEY, Store

POLICY = """
import numpy as np

from crnsim.policies import BasePolicy


class Mine(BasePolicy):
    def select(self, view, rng):
        return np.arange(view.capacity)  # {tag}
"""


def small_grid(runs=2, seed=7, policies=("aoi",)):
    return Grid(Scenario(n_cpi=60), [{"capacity": 2}, {"capacity": 5}], list(policies), runs, seed)


def resume(grid, out, again=None):
    on_result = None if again is None else lambda task, _: again.append(task.name)
    return run_grid(grid, out=out, workers=1, progress=False, resume=True, on_result=on_result)


def rewrite(path, change):
    """Rewrite a task file with ``change(table)`` applied and its metadata kept as is: what
    a flipped byte that still parses gives."""
    arrow = pq.read_table(path)
    table = change(arrow.to_pandas())
    new = pa.Table.from_pandas(table, preserve_index=False)
    pq.write_table(new.replace_schema_metadata(arrow.schema.metadata), path)


@pytest.mark.parametrize(
    "change",
    [
        lambda t: t.assign(mean_gospa=t["mean_gospa"] + 1e-9),  # one digit of a metric
        lambda t: t.assign(seed=t["seed"] + 1),  # a seed
        lambda t: t.assign(run=t["run"] + 1),  # run 1 turned into run 2
        lambda t: t.iloc[:1],  # a row lost
    ],
    ids=["metric", "seed", "run", "row"],
)
def test_a_task_file_whose_contents_changed_is_computed_again_with_a_note(tmp_path, capfd, change):
    full = run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    victim = sorted((tmp_path / ".store").glob("g*.parquet"))[1]
    rewrite(victim, change)
    capfd.readouterr()
    again = []
    got = resume(small_grid(), tmp_path, again)
    assert again == [victim.stem]
    pd.testing.assert_frame_equal(got, full)
    err = capfd.readouterr().err.strip().splitlines()
    assert err == [f"crnsim: note: {victim}: does not verify (damaged); computing this task again"]


def test_random_byte_flips_never_load_other_contents(tmp_path, capfd):
    grid = small_grid(runs=1)
    run_grid(grid, out=tmp_path, workers=1, progress=False)
    task = make_tasks(grid)[0]
    store = Store(tmp_path, grid.fingerprint(), resume=True)
    path = store.path(task)
    good, data = store.load(task), path.read_bytes()
    assert good is not None
    for k in range(0, len(data), max(1, len(data) // 400)):  # ~400 flips over the file
        path.write_bytes(data[:k] + bytes([data[k] ^ 0x10]) + data[k + 1 :])
        got = store.load(task)
        if got is not None:  # the flip hit bytes that do not matter (padding, statistics)
            pd.testing.assert_frame_equal(got, good)
        else:
            assert not path.exists()  # removed, to be computed again
    assert "Traceback" not in capfd.readouterr().err


def test_a_verified_file_of_another_task_of_the_grid_is_computed_again(tmp_path, capfd):
    full = run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    store = tmp_path / ".store"
    a, b = sorted(store.glob("g*.parquet"))[:2]
    b.write_bytes(a.read_bytes())  # whole and verified, but the rows of task a
    capfd.readouterr()
    again = []
    pd.testing.assert_frame_equal(resume(small_grid(), tmp_path, again), full)
    assert again == [b.stem]
    assert "holds rows of another task" in capfd.readouterr().err


def test_a_task_file_without_a_hash_is_computed_again(tmp_path):
    full = run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    victim = sorted((tmp_path / ".store").glob("g*.parquet"))[0]
    arrow = pq.read_table(victim)
    doc = json.loads(arrow.schema.metadata[META_KEY])
    del doc["sha256"]  # as an older crnsim wrote it
    meta = {**arrow.schema.metadata, META_KEY: json.dumps(doc).encode()}
    pq.write_table(arrow.replace_schema_metadata(meta), victim)
    again = []
    pd.testing.assert_frame_equal(resume(small_grid(), tmp_path, again), full)
    assert again == [victim.stem]


def test_a_task_path_that_is_a_folder_is_one_line(tmp_path):
    run_grid(small_grid(), out=tmp_path, workers=1, progress=False)
    victim = sorted((tmp_path / ".store").glob("g*.parquet"))[0]
    victim.unlink()
    victim.mkdir()
    with pytest.raises(ConfigError, match="not a task file crnsim wrote"):
        resume(small_grid(), tmp_path)
    assert victim.is_dir()  # not crnsim's: left alone


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    folder = tmp_path / "code"
    folder.mkdir()
    (folder / "mine_policy.py").write_text(POLICY.format(tag="v1"))
    monkeypatch.syspath_prepend(str(folder))
    yield folder / "mine_policy.py"
    sys.modules.pop("mine_policy", None)


def test_a_users_policy_counts_by_its_source(tmp_path, user_module):
    grid = small_grid(policies=("aoi", "mine_policy:Mine"))
    out = tmp_path / "out"
    before = grid.fingerprint()
    assert "mine_policy:Mine" in grid.sources() and "aoi" not in grid.sources()
    run_grid(grid, out=out, workers=1, progress=False)
    user_module.write_text(POLICY.format(tag="v2"))  # edited between interrupt and resume
    assert grid.fingerprint() != before
    with pytest.raises(ConfigError, match=r"policy 'mine_policy:Mine': its source .* changed"):
        resume(grid, out)
    user_module.write_text(POLICY.format(tag="v1"))  # the same code again: resumes
    resume(grid, out)


def test_a_users_policy_object_and_class_count_by_their_source(user_module):
    import mine_policy

    for policy in (mine_policy.Mine, mine_policy.Mine()):
        grid = small_grid(policies=("aoi", policy))
        before = grid.fingerprint()
        user_module.write_text(POLICY.format(tag="edited"))
        assert grid.fingerprint() != before
        user_module.write_text(POLICY.format(tag="v1"))
        assert grid.fingerprint() == before
