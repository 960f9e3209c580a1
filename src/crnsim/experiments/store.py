"""Finished tasks on disk, so that an interrupted sweep resumes where it stopped.

Each finished task is stored at once, by the process that runs the grid, as a Parquet file in
``DIR/.store`` named after the task, next to the fingerprint of its grid (``grid.json``).
Every task file also carries, in its Parquet metadata, the grid's fingerprint, the task's
name and its seed; a resume checks all three, so it never mixes tasks of two grids, seeds or
versions (the fingerprint includes the crnsim and NumPy versions). A task file that cannot
be read (cut short by a crash) is computed again. The folder itself is locked by
:func:`crnsim.io.results_folder` while a command writes to it.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import Task
from crnsim.io import os_reason, read_regular_file, write_atomic

#: Metadata key of a task file.
META_KEY = b"crnsim.task"

#: Names of the files a store holds (anything else is not crnsim's and is never deleted).
_TASK_FILE = re.compile(r"g\d{3,}-r\d{6,}\.parquet")
_TMP_FILE = re.compile(r"\..+\.tmp")


class Store:
    """Finished tasks on disk: one Parquet file each, written atomically."""

    def __init__(self, out: Path, fingerprint: str, resume: bool) -> None:
        self.dir = Path(out) / ".store"
        self.fingerprint = fingerprint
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
                if found is not None and found != fingerprint:
                    raise ConfigError(
                        f"{self.dir}: holds results of a different grid, seed or version "
                        f"(fingerprint {found}, this one {fingerprint}); use another --out, or "
                        "--force without --resume to start over"
                    )
            elif self.dir.exists():
                self.clear()
            self.dir.mkdir(parents=True, exist_ok=True)
            doc = {"fingerprint": fingerprint}
            write_atomic(meta, lambda tmp: tmp.write_text(json.dumps(doc)))
        except OSError as exc:
            raise ConfigError(f"{self.dir}: {os_reason(exc)}") from None

    def _read_meta(self, meta: Path) -> str | None:
        if not os.path.lexists(meta):
            return None
        try:
            found = json.loads(read_regular_file(meta).decode("utf-8")).get("fingerprint")
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            found = None
        if not isinstance(found, str):
            raise ConfigError(
                f"{meta}: damaged; run without --resume (and with --force) to start over"
            )
        return found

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
            if _TASK_FILE.fullmatch(name) or _TMP_FILE.fullmatch(name) or name == "grid.json":
                (self.dir / name).unlink(missing_ok=True)

    def path(self, task: Task) -> Path:
        return self.dir / f"{task.name}.parquet"

    def done(self, task: Task) -> bool:
        return self.path(task).exists()

    def save(self, task: Task, table: pd.DataFrame) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        doc = {"fingerprint": self.fingerprint, "task": task.name, "seed": task.seed}
        arrow = pa.Table.from_pandas(table, preserve_index=False)
        arrow = arrow.replace_schema_metadata(
            {**(arrow.schema.metadata or {}), META_KEY: json.dumps(doc).encode()}
        )
        write_atomic(self.path(task), lambda tmp: pq.write_table(arrow, tmp))

    def load(self, task: Task) -> pd.DataFrame | None:
        """The stored table of ``task``, or None if its file is damaged (compute it again).

        Raises ConfigError if the file is whole but belongs to another grid or seed.
        """
        import pyarrow.parquet as pq

        path = self.path(task)
        try:
            arrow = pq.read_table(path)
            doc = json.loads((arrow.schema.metadata or {})[META_KEY])
            table = arrow.to_pandas()
        except Exception:  # a file cut short or garbled: the task runs again
            path.unlink(missing_ok=True)
            return None
        found = (doc.get("fingerprint"), doc.get("task"), doc.get("seed"))
        if found != (self.fingerprint, task.name, task.seed):
            raise ConfigError(
                f"{path}: a task of another grid or seed (fingerprint {found[0]}, seed "
                f"{found[2]}; expected {self.fingerprint}, seed {task.seed}); resuming would "
                "mix them: use --force without --resume to start over"
            )
        return table
