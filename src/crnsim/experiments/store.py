"""Finished tasks on disk, so that an interrupted sweep resumes where it stopped.

Each finished task is stored at once, by the process that runs the grid, as a Parquet file in
``DIR/.store`` named after the task, next to the fingerprint of its grid (``grid.json``).
Every task file also carries, in its Parquet metadata, the grid's fingerprint, the task's
name, run and seed, the identity of each row (point, policy) and a SHA-256 of all of these
and of the table's contents (:func:`table_digest`). A resume checks all of them: a file that
cannot be read, does not verify, or whose rows are not its task's, is computed again with a
one-line note; a verified file of another grid (the fingerprint includes the crnsim and NumPy
versions, crnsim's source and the source of every user's policy) is refused, and so is a
resume after a user's policy was edited, naming it. So a resume never mixes tasks of two
grids, seeds, versions or damaged files. The folder itself is locked by
:func:`crnsim.io.results_folder` while a command writes to it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import METRICS, SERIES, Task
from crnsim.experiments.pool import note
from crnsim.io import os_reason, read_regular_file, write_atomic
from crnsim.ownership import STORE_FILE
from crnsim.ownership import TASK_FILE as _TASK_FILE
from crnsim.ownership import TMP_FILE as _TMP_FILE

#: Metadata key of a task file.
META_KEY = b"crnsim.task"

#: Largest task file read (a task's table is a few rows per member).
MAX_TASK_BYTES = 2**30


class Store:
    """Finished tasks on disk: one Parquet file each, written atomically.

    ``sources`` (:meth:`~crnsim.experiments.grid.Grid.sources`) is kept in ``grid.json`` so
    that a resume refused for an edited policy can name it.
    """

    def __init__(
        self,
        out: Path,
        fingerprint: str,
        resume: bool,
        sources: dict[str, list[str]] | None = None,
    ) -> None:
        self.dir = Path(out) / ".store"
        self.fingerprint = fingerprint
        sources = sources or {}
        meta = self.dir / "grid.json"
        try:
            if self.dir.exists():
                self._clean_tmp()
            if resume and self.dir.exists():
                found = self._read_meta(meta)
                if found is None and self._task_files():
                    raise ConfigError(
                        f"{meta}: missing, so the stored tasks cannot be checked; run without "
                        "--resume (and with --force) to start over"
                    )
                if found is not None and found[0] != fingerprint:
                    _refuse_edited(self.dir, found[1], sources)
                    raise ConfigError(
                        f"{self.dir}: holds results of a different grid, seed or version "
                        f"(fingerprint {found[0]}, this one {fingerprint}); use another --out, "
                        "or --force without --resume to start over"
                    )
            elif self.dir.exists():
                self.clear()
            self.dir.mkdir(parents=True, exist_ok=True)
            doc = {"fingerprint": fingerprint, "sources": sources}
            write_atomic(meta, lambda tmp: tmp.write_text(json.dumps(doc)))
        except OSError as exc:
            raise ConfigError(f"{self.dir}: {os_reason(exc)}") from None

    def _read_meta(self, meta: Path) -> tuple[str, dict[str, Any]] | None:
        if not os.path.lexists(meta):
            return None
        try:
            doc = json.loads(read_regular_file(meta).decode("utf-8"))
            found, sources = doc.get("fingerprint"), doc.get("sources", {})
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            found, sources = None, None
        if not isinstance(found, str) or not isinstance(sources, dict):
            raise ConfigError(
                f"{meta}: damaged; run without --resume (and with --force) to start over"
            )
        return found, sources

    def _task_files(self) -> list[str]:
        return [n for n in os.listdir(self.dir) if _TASK_FILE.fullmatch(n)]

    def _clean_tmp(self) -> None:
        """Remove temporary files a killed process left (its tasks are computed again)."""
        for name in os.listdir(self.dir):
            if _TMP_FILE.fullmatch(name):
                (self.dir / name).unlink(missing_ok=True)

    def clear(self) -> None:
        """Delete the stored tasks (crnsim's files only) to start over."""
        for name in os.listdir(self.dir):
            if STORE_FILE.fullmatch(name) and (self.dir / name).is_file():
                (self.dir / name).unlink(missing_ok=True)

    def path(self, task: Task) -> Path:
        return self.dir / f"{task.name}.parquet"

    def done(self, task: Task) -> bool:
        return os.path.lexists(self.path(task))

    def save(self, task: Task, table: pd.DataFrame) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        doc = _identity(self.fingerprint, task)
        doc["sha256"] = table_digest(table, doc)
        arrow = pa.Table.from_pandas(table, preserve_index=False)
        arrow = arrow.replace_schema_metadata(
            {**(arrow.schema.metadata or {}), META_KEY: json.dumps(doc).encode()}
        )
        write_atomic(self.path(task), lambda tmp: pq.write_table(arrow, tmp))

    def load(self, task: Task) -> pd.DataFrame | None:
        """The stored table of ``task``, or None if it must be computed again: its file
        cannot be read, does not verify, or holds rows of another task (a one-line note).

        Raises ConfigError if the file verifies but belongs to another grid, or if the task's
        path is not a file crnsim wrote (a folder, a link).
        """
        path = self.path(task)
        if path.is_symlink() or not path.is_file():
            raise ConfigError(
                f"{path}: not a task file crnsim wrote (a folder or a link); move it away and "
                "resume again"
            )
        try:
            table, doc = _read(path)
        except Exception:  # a file cut short or garbled: the task runs again
            self._again(path, "cannot be read")
            return None
        if not isinstance(doc, dict) or doc.get("sha256") != table_digest(
            table, {k: v for k, v in doc.items() if k != "sha256"}
        ):
            self._again(path, "does not verify (damaged)")
            return None
        if doc.get("fingerprint") != self.fingerprint:
            raise ConfigError(
                f"{path}: a task of another grid or seed (fingerprint "
                f"{doc.get('fingerprint')}, seed {doc.get('seed')}; expected "
                f"{self.fingerprint}, seed {task.seed}); resuming would mix them: use --force "
                "without --resume to start over"
            )
        expected = _identity(self.fingerprint, task)
        if {k: v for k, v in doc.items() if k != "sha256"} != expected or not _rows_match(
            table, task
        ):
            self._again(path, "holds rows of another task")
            return None
        return table

    def _again(self, path: Path, why: str) -> None:
        note(f"{path}: {why}; computing this task again")
        path.unlink(missing_ok=True)
        return None


def _read(path: Path) -> tuple[pd.DataFrame, Any]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = read_regular_file(path, max_bytes=MAX_TASK_BYTES)
    arrow = pq.read_table(pa.BufferReader(data))
    doc = json.loads((arrow.schema.metadata or {})[META_KEY])
    return arrow.to_pandas(), doc


def _identity(fingerprint: str, task: Task) -> dict[str, Any]:
    """What a task file says it is: its grid, task, run, seed and rows (point, policy)."""
    return {
        "fingerprint": fingerprint,
        "task": task.name,
        "run": task.run,
        "seed": task.seed,
        "rows": [[point, name] for point, _, name, _ in task.members],
    }


#: The columns of a task's table (:func:`crnsim.experiments.blocks.run_task`), in order.
def _columns() -> list[str]:
    return ["point", "policy", "run", "seed", *METRICS, "n_periods", "ecdf",
            *(f"{k}_t" for k in SERIES)]  # fmt: skip


def _rows_match(table: pd.DataFrame, task: Task) -> bool:
    """Whether ``table`` has the columns of a task's table and one row per member of
    ``task``, in order, of its run and seed."""
    if list(table.columns) != _columns() or len(table) != len(task.members):
        return False
    try:
        return (
            [int(p) for p in table["point"]] == [m[0] for m in task.members]
            and list(table["policy"]) == [m[2] for m in task.members]
            and all(int(r) == task.run for r in table["run"])
            and all(int(s) == task.seed for s in table["seed"])
        )
    except (TypeError, ValueError, OverflowError):
        return False


def table_digest(table: pd.DataFrame, doc: dict[str, Any]) -> str:
    """SHA-256 of ``doc`` (JSON) and of a table's index, column names, dtypes and values:
    two tables of one digest are equal, whatever the bytes of the files that held them.

    A cell of an object column counts by its kind and value: a string by its UTF-8 bytes, a
    list or array by its float64 bytes (a list stored comes back as an array)."""
    h = hashlib.sha256(json.dumps(doc, sort_keys=True).encode())
    h.update(repr((len(table), str(table.index.dtype))).encode())
    h.update(np.ascontiguousarray(table.index.to_numpy()).tobytes())
    for name in table.columns:
        col = table[name]
        h.update(repr((str(name), str(col.dtype))).encode())
        values = col.to_numpy()
        if isinstance(col.dtype, np.dtype) and values.dtype != object:
            h.update(np.ascontiguousarray(values).tobytes())
            continue
        for cell in values:
            if isinstance(cell, str):
                data = cell.encode("utf-8", "surrogatepass")
                h.update(b"s%d:" % len(data) + data)
            elif isinstance(cell, list | tuple | np.ndarray):
                arr = np.ascontiguousarray(np.asarray(cell, dtype=np.float64))
                h.update(b"a%d:" % arr.size + arr.tobytes())
            else:
                h.update(b"o" + repr(cell).encode())
    return h.hexdigest()


def _refuse_edited(store: Path, stored: dict[str, Any], sources: dict[str, list[str]]) -> None:
    """ConfigError naming a user's policy whose source changed since the store was written."""
    for name, (path, digest) in sources.items():
        old = stored.get(name)
        if isinstance(old, list) and len(old) == 2 and old[1] != digest:
            raise ConfigError(
                f"policy {name!r}: its source {path} changed since the results in {store} "
                "were stored; resuming would mix two versions of it: use --force without "
                "--resume to start over"
            )
