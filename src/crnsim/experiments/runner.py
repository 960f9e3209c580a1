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

import contextlib
import itertools
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack, contextmanager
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
from crnsim.io import ResultsFolder, check_output, results_folder
from crnsim.limits import cap_workers, check_memory, estimate_bytes, usable_cores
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
#: Fresh local pools started after workers died, before a sweep gives up.
POOL_RETRIES = 3


def note(message: str) -> None:
    """A one-line note on stderr (a capped option, a retry)."""
    print(f"crnsim: note: {message}", file=sys.stderr, flush=True)


def _worker_init(parent: int) -> None:
    """Initializer of a local pool worker: die with the parent, leave Ctrl-C to it.

    On Linux, prctl(PR_SET_PDEATHSIG, SIGKILL) makes the kernel kill the worker when its
    parent dies, even by SIGKILL; SIGINT is ignored, so that a Ctrl-C in the terminal reaches
    the parent only, which then stops the pool; SIGTERM ends the worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in (signal.SIGTERM, signal.SIGHUP):  # not the command line's handlers
        signal.signal(sig, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):  # pragma: no cover - no prctl
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def local_pool(n_workers: int) -> ProcessPoolExecutor:
    """A local process pool whose workers die with this process."""
    return ProcessPoolExecutor(
        max_workers=n_workers, initializer=_worker_init, initargs=(os.getpid(),)
    )


def close_pool(pool: ProcessPoolExecutor, *, kill: bool) -> None:
    """Shut ``pool`` down; with ``kill``, stop its workers now (an error or an interrupt)."""
    if kill:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            if proc.is_alive():
                proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)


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
    """Refuse a grid whose runs (one per worker at a time) and rows exceed the memory."""
    worst, rows = grid.scenario(0), 0.0
    for i, _ in grid.combos():
        sc = grid.scenario(i)
        rows += row_bytes(sc) * grid.runs
        if estimate_bytes(sc) > estimate_bytes(worst):
            worst = sc
    from crnsim.limits import GIB, available_memory

    if rows > available_memory():
        raise ConfigError(
            f"the grid's {grid.n_simulations} result rows need about {rows / GIB:.3g} GiB of "
            "memory, more than this machine has available; see docs/reliability.md"
        )
    check_memory(worst, copies=n_workers, what="a grid point")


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
        Show a progress bar; it counts simulations (point × policy × run).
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
            store = Store(folder.path, grid.fingerprint(), resume)
        results: dict[str, pd.DataFrame] = {}
        if store is not None and resume:
            for task in tasks:
                stored = store.load(task) if store.done(task) else None
                if stored is not None:
                    results[task.name] = stored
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


def unfinished(tasks: Iterable[Task], results: dict[str, pd.DataFrame]) -> Iterator[Task]:
    """The tasks without a table in ``results`` yet, in order, made as they are taken."""
    return (t for t in tasks if t.name not in results)


def run_local(
    tasks: Sequence[Task],
    finished: Callable[[Task, pd.DataFrame], None],
    results: dict[str, pd.DataFrame],
    n_workers: int,
    block_seconds: float,
    block_tasks: int | None,
) -> None:
    """Run the tasks not in ``results`` on a local pool; if a worker dies, run what is left
    on a fresh pool.

    A dead worker breaks a ProcessPoolExecutor (every pending block fails with
    BrokenProcessPool); the tasks not finished are sent again to a new pool, at most
    POOL_RETRIES times. ``finished`` takes each task once, so nothing is lost or doubled.
    """
    for attempt in range(POOL_RETRIES + 1):
        n_left = len(tasks) - len(results)
        if not n_left:
            return
        if attempt:
            note(
                f"a worker process died; running the {n_left} unfinished tasks on a fresh "
                f"pool (retry {attempt} of {POOL_RETRIES})"
            )
        pool = local_pool(n_workers)
        broken = True
        try:
            run_blocks(
                pool,
                unfinished(tasks, results),
                finished,
                n_tasks=n_left,
                n_workers=n_workers,
                block_seconds=block_seconds,
                block_tasks=block_tasks,
            )
            broken = False
        except BrokenProcessPool:
            continue
        finally:
            close_pool(pool, kill=broken)
    if len(tasks) > len(results):
        raise ConfigError(
            f"worker processes died {POOL_RETRIES + 1} times (out of memory?); the finished "
            "runs are kept: run the same command with --resume to continue"
        )


#: Blocks sent ahead per worker: enough that no worker waits for its next block, few enough
#: that a grid of millions of tasks holds only these in memory (tasks are made as sent).
AHEAD_PER_WORKER = 2


def run_blocks(
    pool: Executor,
    tasks: Iterable[Task],
    finished: Callable[[Task, pd.DataFrame], None],
    *,
    n_tasks: int | None = None,
    n_workers: int,
    block_seconds: float = BLOCK_SECONDS,
    block_tasks: int | None = None,
) -> None:
    """Run ``tasks`` on ``pool`` in blocks; call ``finished(task, table)`` as blocks finish.

    Without ``block_tasks``, each worker first gets one block of PROBE_TASKS tasks, timed task
    by task where it runs; when the first of these is back, the rest go out in blocks of
    :func:`block_size` tasks, sized from its last task's duration. At most AHEAD_PER_WORKER
    blocks per worker wait or run at a time; the next is taken from ``tasks`` (an iterator
    is fine: give its length as ``n_tasks``) as one comes back. ``finished`` is called in
    this process, in completion order.
    On an error or an interrupt, blocks not yet started are cancelled.
    """
    source = iter(tasks)
    left = len(tasks) if n_tasks is None else n_tasks  # type: ignore[arg-type]
    pending: dict[Future[Any], tuple[Task, ...]] = {}
    timed: set[Future[Any]] = set()
    size = block_tasks

    def send(n: int, *, probe: bool = False) -> bool:
        nonlocal left
        block = tuple(itertools.islice(source, n))
        if not block:
            return False
        left -= len(block)
        fut = pool.submit(_timed_block if probe else run_block, block)
        pending[fut] = block
        if probe:
            timed.add(fut)
        return True

    def top_up() -> None:
        while size is not None and len(pending) < AHEAD_PER_WORKER * n_workers and send(size):
            pass

    if size is None:
        for _ in range(n_workers):
            send(PROBE_TASKS, probe=True)
    top_up()
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                block = pending.pop(fut)
                if fut in timed:
                    tables, seconds = fut.result()
                    if size is None:
                        size = block_size(
                            seconds[-1],
                            n_tasks=left,
                            n_workers=n_workers,
                            block_seconds=block_seconds,
                        )
                else:
                    tables = fut.result()
                for task, table in zip(block, tables, strict=True):
                    finished(task, table)
            top_up()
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
