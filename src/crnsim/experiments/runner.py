"""Running a grid's tasks: in this process, on a local process pool or a Dask cluster.

Tasks go out to workers in *blocks* of consecutive tasks, each a few seconds of work
(:mod:`crnsim.experiments.blocks`), so that scheduling costs little next to computing.
Blocks come back as they finish, on a local process pool (:mod:`crnsim.experiments.pool`)
or a Dask cluster (``backend="dask"``, :mod:`crnsim.experiments.dask`). Each finished task
is stored at once, by this process, in a :class:`~crnsim.experiments.store.Store`;
``resume=True`` skips the stored ones, so an interrupted sweep loses only the tasks in
flight and, resumed, ends with the same tables as an uninterrupted one. Results do not
depend on the backend, the number of workers, the block size or the order in which blocks
finish: a task's table depends on the task only, and :func:`assemble` takes each task once,
in a fixed order.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.blocks import (
    AHEAD_PER_WORKER,
    BLOCK_SECONDS,
    BLOCKS_PER_WORKER,
    PROBE_TASKS,
    block_size,
    make_blocks,
    run_block,
    run_blocks,
    run_task,
    unfinished,
)
from crnsim.experiments.grid import SERIES, THRESHOLDS, Grid, Task, make_tasks
from crnsim.experiments.pool import POOL_RETRIES, close_pool, local_pool, note, run_local
from crnsim.experiments.store import Store
from crnsim.io import ResultsFolder, check_output, results_folder
from crnsim.limits import (
    cap_workers,
    check_memory,
    estimate_bytes,
    member_bytes,
    usable_cores,
)
from crnsim.policies import label
from crnsim.scenario import Scenario

__all__ = [  # the names this module always offered, wherever they live now
    "AHEAD_PER_WORKER",
    "BACKENDS",
    "BLOCKS_PER_WORKER",
    "BLOCK_SECONDS",
    "POOL_RETRIES",
    "PROBE_TASKS",
    "Progress",
    "assemble",
    "block_size",
    "check_grid_memory",
    "check_options",
    "close_pool",
    "default_workers",
    "grid_folder",
    "local_pool",
    "make_blocks",
    "note",
    "resolve_backend",
    "run_block",
    "run_blocks",
    "run_grid",
    "run_local",
    "run_task",
    "unfinished",
    "where_it_runs",
]


@dataclass
class Progress:
    """A rich progress bar (or nothing, when ``enabled`` is false)."""

    total: int
    description: str = "simulations (point × policy × run)"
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
    return usable_cores()


#: Largest ``block_seconds`` (an hour of work per block).
MAX_BLOCK_SECONDS = 3600.0
#: Largest ``block_tasks``.
MAX_BLOCK_TASKS = 1_000_000


def check_options(
    *, block_seconds: float, block_tasks: int | None, workers: int | None = None
) -> None:
    """Raise ConfigError on a block size or worker count that cannot run."""
    if (
        isinstance(block_seconds, bool)
        or not isinstance(block_seconds, int | float)
        or not 0 < block_seconds <= MAX_BLOCK_SECONDS
    ):
        raise ConfigError(
            f"--block-seconds must be a number in (0, {MAX_BLOCK_SECONDS:.0f}], got {block_seconds}"
        )
    if block_tasks is not None and (
        isinstance(block_tasks, bool)
        or not isinstance(block_tasks, int)
        or not 1 <= block_tasks <= MAX_BLOCK_TASKS
    ):
        raise ConfigError(
            f"block_tasks must be an integer from 1 to {MAX_BLOCK_TASKS}, got {block_tasks!r}"
        )
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(f"--workers must be an integer of at least 1, got {workers!r}")


#: Bytes one simulation's row of a grid table takes in memory: its ECDF and its per-period
#: series are lists of Python floats (about 32 bytes each), plus the row itself.
def row_bytes(sc: Scenario) -> float:
    return 32.0 * (len(THRESHOLDS) + len(SERIES) * sc.update_prob * sc.n_cpi) + 2000.0


def check_grid_memory(grid: Grid, n_workers: int) -> None:
    """Refuse a grid whose tasks (one per worker at a time, each a network group with all
    its fusion centers) and rows exceed the memory."""
    rows, worst, worst_need = 0.0, [grid.scenario(0)], -1.0
    for group in make_tasks(grid).groups:
        scenarios = [grid.scenario(i) for i, *_ in group]
        rows += sum(row_bytes(sc) for sc in scenarios) * grid.runs
        need = estimate_bytes(scenarios[0]) + sum(member_bytes(sc) for sc in scenarios[1:])
        if need > worst_need:
            worst, worst_need = scenarios, need
    from crnsim.limits import GIB, available_memory

    if rows > available_memory():
        raise ConfigError(
            f"the grid's {grid.n_simulations} result rows need about {rows / GIB:.3g} GiB of "
            "memory, more than this machine has available; see docs/reliability.md"
        )
    what = "a grid point" if len(worst) == 1 else "a grid task (one network's fusion centers)"
    check_memory(worst[0], copies=n_workers, what=what, members=worst[1:])


BACKENDS = ("local", "dask")


def where_it_runs(backend: str, scheduler: str | None, n_workers: int | None) -> str:
    """Where a grid's work runs, for a report: "2 workers", "1 Dask worker", "the Dask
    cluster at tcp://…"."""
    if scheduler is not None:
        return f"the Dask cluster at {scheduler}"
    kind = "Dask worker" if backend == "dask" else "worker"
    return f"{n_workers} {kind}{'s' if n_workers != 1 else ''}"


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
    out: Path | ResultsFolder | None = None,
    workers: int | None = None,
    resume: bool = False,
    backend: str | None = None,
    scheduler: str | None = None,
    executor: Executor | None = None,
    block_seconds: float = BLOCK_SECONDS,
    block_tasks: int | None = None,
    progress: bool = True,
    on_result: Callable[[Task, pd.DataFrame], None] | None = None,
    force: bool = False,
    yes: bool = False,
) -> pd.DataFrame:
    """Run every task of ``grid`` and return one tidy row per (point, policy, run).

    Parameters
    ----------
    grid
        The experiment.
    out
        Results folder of the task store (needed for ``resume``), a path or a locked
        :class:`~crnsim.io.ResultsFolder`; without it nothing is stored. It is locked while
        the grid runs; a folder holding results needs ``resume`` or ``force``.
    workers
        Worker processes of the local pool, or of the Dask ``LocalCluster`` that
        ``backend="dask"`` starts without a ``scheduler``; default all cores. With the local
        backend, 1 runs in this process. More than the usable cores is capped, with a note.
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
        Show a progress bar; it counts simulations (point × policy × run). Before the
        first run of this crnsim version the engine is compiled here, once, saying so
        (:func:`crnsim.status.ensure_compiled`; silently with ``progress=False``).
    on_result
        Called in this process with each finished task and its table, once per task.
    force
        Start over in an ``out`` that holds results (only crnsim's files are deleted).
    yes
        Run a grid of more than MAX_SIMULATIONS simulations.

    Returns
    -------
    DataFrame
        Columns: the grid's point fields, ``policy`` (each policy's label, see
        :class:`~crnsim.experiments.grid.Grid`), ``run``, ``seed``, the METRICS,
        ``n_periods`` and the per-run curves ``ecdf`` (at THRESHOLDS) and ``*_t``. The same
        for every backend, number of workers and block size.
    """
    grid.validate(yes=yes)
    check_options(block_seconds=block_seconds, block_tasks=block_tasks, workers=workers)
    backend = resolve_backend(backend, scheduler, workers=workers, executor=executor)
    if resume and out is None:
        raise ConfigError("--resume needs an output directory")
    if out is not None and not isinstance(out, ResultsFolder):
        check_output(out, force=force, resume=resume)
    if executor is not None:  # the caller's executor: its size is the caller's
        n_workers = workers or default_workers()
    else:
        n_workers = 1 if scheduler is not None else cap_workers(workers, note=note)
    check_grid_memory(grid, n_workers)
    tasks = make_tasks(grid)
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

            pool, n_workers = stack.enter_context(
                dask_executor(scheduler, None if scheduler else n_workers)
            )
        folder = out
        if out is not None and not isinstance(out, ResultsFolder):
            folder = stack.enter_context(results_folder(out, force=force, resume=resume))
        store = None
        if isinstance(folder, ResultsFolder):
            store = Store(folder.path, grid.fingerprint(), resume, grid.sources())
        results: dict[str, pd.DataFrame] = {}
        if store is not None and resume:
            for task in tasks:
                stored = store.load(task) if store.done(task) else None
                if stored is not None:
                    results[task.name] = stored
        if len(results) < len(tasks):  # compile here first, saying so, not in every worker
            from crnsim.status import ensure_compiled

            ensure_compiled(enabled=progress)
        bar = stack.enter_context(Progress(grid.n_simulations, enabled=progress))
        bar.advance(sum(len(t.members) for t in tasks if t.name in results) if results else 0)

        def finished(task: Task, table: pd.DataFrame) -> None:
            if task.name in results:  # a block that ran twice: the first copy counts
                return
            results[task.name] = table
            if store is not None:
                store.save(task, table)
            if on_result is not None:
                on_result(task, table)
            bar.advance(len(task.members))

        n_todo = len(tasks) - len(results)
        if pool is None and (n_workers == 1 or n_todo <= 1):
            for task in unfinished(tasks, results):
                finished(task, run_task(task))
        elif n_todo and pool is not None:
            run_blocks(
                pool,
                unfinished(tasks, results),
                finished,
                n_tasks=n_todo,
                n_workers=n_workers,
                block_seconds=block_seconds,
                block_tasks=block_tasks,
            )
        elif n_todo:
            run_local(tasks, finished, results, n_workers, block_seconds, block_tasks)
    return assemble(grid, tasks, results)


@contextmanager
def grid_folder(
    grid: Grid,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    yes: bool = False,
    workers: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    block_seconds: float = BLOCK_SECONDS,
) -> Iterator[ResultsFolder]:
    """The locked results folder of a grid, after every check that needs no work.

    The grid, the options and the memory estimate are checked before ``out`` is touched;
    pass the folder to :func:`run_grid` and write the final files into ``folder.stage()``:
    they replace the old ones when the block ends without an error.
    """
    grid.validate(yes=yes)
    check_options(block_seconds=block_seconds, block_tasks=None, workers=workers)
    resolve_backend(backend, scheduler, workers=workers)
    if scheduler is None:
        check_grid_memory(grid, cap_workers(workers))
    with results_folder(out, force=force, resume=resume) as folder:
        yield folder


def point_value(grid: Grid, i: int, name: str) -> Any:
    """Point ``i``'s value of ``name``: its own, else its scenario's; None where its kinds
    have no such option (a dotted option of another point's kind)."""
    if name in grid.points[i]:
        return grid.points[i][name]
    try:
        return grid.scenario(i).get(name)
    except ConfigError:
        return None


def assemble(grid: Grid, tasks: Iterable[Task], results: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One tidy table in a fixed order, whatever order the tasks finished in."""
    table = pd.concat([results[t.name] for t in tasks], ignore_index=True)
    fields = sorted({k for p in grid.points for k in p})
    for f in fields:
        table.insert(0, f, [point_value(grid, int(i), f) for i in table["point"]])
    order = {(i, label(p)): k for k, (i, p) in enumerate(grid.combos())}
    table["_order"] = [order[(i, p)] for i, p in zip(table["point"], table["policy"], strict=True)]
    table = table.sort_values(["_order", "run"], kind="stable", ignore_index=True)
    return table.drop(columns=["_order", "point"])
