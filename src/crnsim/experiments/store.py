"""Finished tasks on disk, so that an interrupted sweep resumes where it stopped.

Each finished task is stored at once, by the process that runs the grid, as a Parquet file in
``DIR/.store`` named after the task, next to the fingerprint of its grid (``grid.json``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import Task
from crnsim.io import write_atomic


class Store:
    """Finished tasks on disk: one Parquet file each, written atomically."""

    def __init__(self, out: Path, fingerprint: str, resume: bool) -> None:
        self.dir = Path(out) / ".store"
        meta = self.dir / "grid.json"
        if resume and meta.exists():
            found = json.loads(meta.read_text()).get("fingerprint")
            if found != fingerprint:
                raise ConfigError(
                    f"{self.dir}: holds results of a different grid; use another --out, or "
                    "run without --resume to start over"
                )
        elif self.dir.exists():
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        write_atomic(meta, lambda tmp: tmp.write_text(json.dumps({"fingerprint": fingerprint})))

    def path(self, task: Task) -> Path:
        return self.dir / f"{task.name}.parquet"

    def done(self, task: Task) -> bool:
        return self.path(task).exists()

    def save(self, task: Task, table: pd.DataFrame) -> None:
        write_atomic(self.path(task), lambda tmp: table.to_parquet(tmp, index=False))

    def load(self, task: Task) -> pd.DataFrame:
        return pd.read_parquet(self.path(task))
