"""Running a grid's tasks: in this process, on a local process pool or a Dask cluster.

Tasks go out to workers in *blocks* of consecutive tasks, each a few seconds of work
(:func:`block_size`), so that scheduling costs little next to computing. Blocks come back as
they finish, on a local process pool or a Dask cluster (``backend="dask"``,
:mod:`crnsim.experiments.dask`). Each finished task is stored at once, by this process, in a
:class:`~crnsim.experiments.store.Store`; ``resume=True`` skips the stored ones, so an
interrupted sweep loses only the tasks in flight and, resumed, ends with the same tables as an
uninterrupted one. Results do not depend on the backend, the number of workers, the block size
or the order in which blocks finish: a task's table depends on the task only, and
:func:`assemble` takes each task once, in a fixed order.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import (
    METRICS,
    SERIES,
    THRESHOLDS,
    Grid,
    Task,
    fresh_policy,
    make_tasks,
)
from crnsim.experiments.store import Store
from crnsim.policies import label
from crnsim.scenario import Scenario
from crnsim.simulation import simulate_group


def run_task(task: Task) -> pd.DataFrame:
    """Run one task; one row per (point, policy) with summaries and reduced curves."""
    rows = []
    members = [
        (Scenario(**{**task.base, **overrides}), fresh_policy(spec))
        for _, overrides, _, spec in task.members
    ]
    # One network for the whole task, consumed block by block by every member's FC.
    results = simulate_group([sc for sc, _ in members], [p for _, p in members], task.seed)
    for (point, _, name, _), result in zip(task.members, results, strict=True):
        summary = result.summary()
        periods = result.periods
        rows.append(
            {
                "point": point,
                "policy": name,
                "run": task.run,
                "seed": task.seed,
                **{k: summary[k] for k in METRICS},
                "n_periods": len(periods),
                "ecdf": result.ecdf(THRESHOLDS).tolist(),
                **{f"{k}_t": periods[k].to_numpy(dtype=float).tolist() for k in SERIES},
            }
        )
    return pd.DataFrame(rows)


def run_block(tasks: Sequence[Task]) -> list[pd.DataFrame]:
    """Run a block of tasks, one after the other; one table per task, in order.

    The unit of work sent to a worker (a top-level function, so it pickles by reference).
    """
    return [run_task(task) for task in tasks]


def _timed_block(tasks: Sequence[Task]) -> tuple[list[pd.DataFrame], list[float]]:
    """:func:`run_block` and the duration of each task in seconds, measured where it ran."""
    tables, seconds = [], []
    for task in tasks:
        t0 = time.perf_counter()
        tables.append(run_task(task))
        seconds.append(time.perf_counter() - t0)
    return tables, seconds


#: Target duration of one block of tasks, in seconds (``block_seconds``).
BLOCK_SECONDS = 2.0

#: Blocks per worker at least, so that the last blocks to finish keep every worker busy.
BLOCKS_PER_WORKER = 4

#: Tasks in each first, timed block: the first task in a fresh worker also pays its imports
#: and compilation, so the last one is the measure.
PROBE_TASKS = 2


def block_size(
    task_seconds: float, *, n_tasks: int, n_workers: int, block_seconds: float = BLOCK_SECONDS
) -> int:
    """Tasks per block: ``block_seconds`` of work, but at least BLOCKS_PER_WORKER per worker.

    Parameters
    ----------
    task_seconds
        Measured duration of one task.
    n_tasks
        Tasks left to send.
    n_workers
        Workers (worker threads) that will share them.
    block_seconds
        Target duration of one block.

    Returns
    -------
    int
        ``min(round(block_seconds / task_seconds), ceil(n_tasks / (4 n_workers)))``, at
        least 1.
    """
    by_time = round(block_seconds / max(task_seconds, 1e-9))
    by_balance = math.ceil(n_tasks / (BLOCKS_PER_WORKER * max(n_workers, 1)))
    return max(1, min(by_time, by_balance))


def make_blocks(tasks: Sequence[Task], size: int) -> list[tuple[Task, ...]]:
    """Consecutive blocks of ``size`` tasks (the last one shorter), in order."""
    return [tuple(tasks[i : i + size]) for i in range(0, len(tasks), size)]


@dataclass
class Progress:
    """A rich progress bar (or nothing, when ``enabled`` is false)."""

    total: int
    description: str = "runs"
    enabled: bool = True
    _bar: Any = field(default=None, init=False, repr=False)
    _task: Any = field(default=None, init=False, repr=False)

    def __enter__(self) -> Progress:
        if self.enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                transient=False,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(self.description, total=self.total)
        return self

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.advance(self._task, n)

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


BACKENDS = ("local", "dask")


def resolve_backend(
    backend: str | None,
    scheduler: str | None,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
) -> str:
    """The backend to use, ``local`` or ``dask``; raise ConfigError on a contradiction.

    No backend means ``dask`` if a scheduler address is given, else ``local``.
    """
    if backend is None:
        backend = "dask" if scheduler is not None else "local"
    if backend not in BACKENDS:
        raise ConfigError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "local" and scheduler is not None:
        raise ConfigError("--scheduler needs --backend dask")
    if backend == "dask" and executor is not None:
        raise ConfigError("executor= and --backend dask are two ways to run: give one")
    if scheduler is not None and workers is not None:
        raise ConfigError(
            "--workers starts a local cluster; with --scheduler the cluster's workers are "
            "the ones started with `dask worker`"
        )
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    return backend


def run_grid(
    grid: Grid,
    *,
    out: Path | None = None,
    workers: int | None = None,
    resume: bool = False,
    backend: str | None = None,
    scheduler: str | None = None,
    executor: Executor | None = None,
    block_seconds: float = BLOCK_SECONDS,
    block_tasks: int | None = None,
    progress: bool = True,
    on_result: Callable[[Task, pd.DataFrame], None] | None = None,
) -> pd.DataFrame:
    """Run every task of ``grid`` and return one tidy row per (point, policy, run).

    Parameters
    ----------
    grid
        The experiment.
    out
        Directory of the task store (needed for ``resume``); without it nothing is stored.
    workers
        Worker processes of the local pool, or of the Dask ``LocalCluster`` that
        ``backend="dask"`` starts without a ``scheduler``; default all cores. With the local
        backend, 1 runs in this process.
    resume
        Skip tasks already stored in ``out`` by the same grid.
    backend
        ``"local"`` (a process pool on this machine) or ``"dask"`` (a ``dask.distributed``
        cluster; needs the extra ``crnsim[distributed]``). Default: ``"dask"`` if
        ``scheduler`` is given, else ``"local"``.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``) to send the work to.
    executor
        Any ``concurrent.futures.Executor`` to use instead of a process pool.
    block_seconds
        Target duration of a block of tasks, in seconds: the first blocks are small and
        timed where they run; the rest go out in blocks of :func:`block_size` tasks.
    block_tasks
        Tasks per block, instead of sizing blocks from ``block_seconds``.
    progress
        Show a progress bar (it advances per task).
    on_result
        Called in this process with each finished task and its table, once per task.

    Returns
    -------
    DataFrame
        Columns: the grid's point fields, ``policy`` (each policy's label, see
        :class:`~crnsim.experiments.grid.Grid`), ``run``, ``seed``, the METRICS,
        ``n_periods`` and the per-run curves ``ecdf`` (at THRESHOLDS) and ``*_t``. The same
        for every backend, number of workers and block size.
    """
    grid.validate()
    backend = resolve_backend(backend, scheduler, workers=workers, executor=executor)
    if resume and out is None:
        raise ConfigError("--resume needs an output directory")
    if not block_seconds > 0:
        raise ConfigError(f"--block-seconds must be positive, got {block_seconds}")
    if block_tasks is not None and block_tasks < 1:
        raise ConfigError(f"block_tasks must be at least 1, got {block_tasks}")
    tasks = make_tasks(grid)
    n_workers = workers or default_workers()
    if (
        backend == "dask"
        or isinstance(executor, ProcessPoolExecutor)
        or (executor is None and n_workers > 1)
    ):
        grid.digests()  # a policy that cannot be pickled to workers: one line, before any work
    with ExitStack() as stack:
        pool = executor
        if backend == "dask":  # connect first: a bad address must not touch the store
            from crnsim.experiments.dask import dask_executor

            pool, n_workers = stack.enter_context(dask_executor(scheduler, workers))
        store = Store(out, grid.fingerprint(), resume) if out is not None else None
        results: dict[str, pd.DataFrame] = {}
        todo = []
        for task in tasks:
            if store is not None and store.done(task):
                results[task.name] = store.load(task)
            else:
                todo.append(task)
        bar = stack.enter_context(Progress(len(tasks), enabled=progress))
        bar.advance(len(tasks) - len(todo))

        def finished(task: Task, table: pd.DataFrame) -> None:
            if task.name in results:  # a block that ran twice: the first copy counts
                return
            results[task.name] = table
            if store is not None:
                store.save(task, table)
            if on_result is not None:
                on_result(task, table)
            bar.advance()

        if pool is None and (n_workers == 1 or len(todo) <= 1):
            for task in todo:
                finished(task, run_task(task))
        elif todo:
            if pool is None:
                pool = stack.enter_context(ProcessPoolExecutor(max_workers=n_workers))
            run_blocks(
                pool,
                todo,
                finished,
                n_workers=n_workers,
                block_seconds=block_seconds,
                block_tasks=block_tasks,
            )
    return assemble(grid, tasks, results)


def run_blocks(
    pool: Executor,
    tasks: Sequence[Task],
    finished: Callable[[Task, pd.DataFrame], None],
    *,
    n_workers: int,
    block_seconds: float = BLOCK_SECONDS,
    block_tasks: int | None = None,
) -> None:
    """Run ``tasks`` on ``pool`` in blocks; call ``finished(task, table)`` as blocks finish.

    Without ``block_tasks``, each worker first gets one block of PROBE_TASKS tasks, timed task
    by task where it runs; when the first of these is back, the rest go out in blocks of
    :func:`block_size` tasks, sized from its last task's duration. ``finished`` is called in
    this process, in completion order.
    On an error or an interrupt, blocks not yet started are cancelled.
    """
    queue = list(tasks)
    pending: dict[Future[Any], tuple[Task, ...]] = {}
    timed: set[Future[Any]] = set()

    def submit(size: int) -> None:
        nonlocal queue
        for block in make_blocks(queue, size):
            pending[pool.submit(run_block, block)] = block
        queue = []

    if block_tasks is None:
        for block in make_blocks(queue[: PROBE_TASKS * n_workers], PROBE_TASKS):
            probe = pool.submit(_timed_block, block)
            pending[probe] = block
            timed.add(probe)
        queue = queue[PROBE_TASKS * n_workers :]
    else:
        submit(block_tasks)
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                block = pending.pop(fut)
                if fut in timed:
                    tables, seconds = fut.result()
                    if queue:
                        submit(
                            block_size(
                                seconds[-1],
                                n_tasks=len(queue),
                                n_workers=n_workers,
                                block_seconds=block_seconds,
                            )
                        )
                else:
                    tables = fut.result()
                for task, table in zip(block, tables, strict=True):
                    finished(task, table)
    finally:
        for fut in pending:
            fut.cancel()


def assemble(grid: Grid, tasks: Iterable[Task], results: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One tidy table in a fixed order, whatever order the tasks finished in."""
    table = pd.concat([results[t.name] for t in tasks], ignore_index=True)
    fields = sorted({k for p in grid.points for k in p})
    for f in fields:
        table.insert(0, f, [grid.points[i].get(f, getattr(grid.base, f)) for i in table["point"]])
    order = {(i, label(p)): k for k, (i, p) in enumerate(grid.combos())}
    table["_order"] = [order[(i, p)] for i, p in zip(table["point"], table["policy"], strict=True)]
    table = table.sort_values(["_order", "run"], kind="stable", ignore_index=True)
    return table.drop(columns=["_order", "point"])
