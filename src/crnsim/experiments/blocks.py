"""Tasks in blocks: what a worker runs, how large a block is, and how blocks are sent.

A block is a few consecutive tasks, a few seconds of work (:func:`block_size`), so that
scheduling costs little next to computing. :func:`run_blocks` sends them to any
``concurrent.futures`` executor (a local pool, :mod:`crnsim.experiments.pool`; a Dask
cluster, :mod:`crnsim.experiments.dask`; threads), a few ahead of the workers, and hands
each finished task back in completion order. A task's table depends on the task only.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from typing import Any

import pandas as pd

from crnsim.experiments.grid import METRICS, SERIES, THRESHOLDS, Task, fresh_policy
from crnsim.model.sections import merged
from crnsim.scenario import Scenario
from crnsim.simulation import simulate_group


def run_task(task: Task) -> pd.DataFrame:
    """Run one task; one row per (point, policy) with summaries and reduced curves."""
    rows = []
    members = [
        (Scenario(**merged(task.base, overrides)), fresh_policy(spec))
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


def unfinished(tasks: Iterable[Task], results: dict[str, pd.DataFrame]) -> Iterator[Task]:
    """The tasks without a table in ``results`` yet, in order, made as they are taken."""
    return (t for t in tasks if t.name not in results)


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
    watch: Any = None,
) -> None:
    """Run ``tasks`` on ``pool`` in blocks; call ``finished(task, table)`` as blocks finish.

    Without ``block_tasks``, each worker first gets one block of PROBE_TASKS tasks, timed task
    by task where it runs; when the first of these is back, the rest go out in blocks of
    :func:`block_size` tasks, sized from its last task's duration. At most AHEAD_PER_WORKER
    blocks per worker wait or run at a time; the next is taken from ``tasks`` (an iterator
    is fine: give its length as ``n_tasks``) as one comes back. ``finished`` is called in
    this process, in completion order.
    On an error or an interrupt, blocks not yet started are cancelled.

    ``watch`` (a :class:`crnsim.experiments.pool.StallWatch` of ``pool``) sends the blocks
    and is asked every WATCH_SECONDS to find stalled workers; it is told each block's
    expected duration once the first timed block is back.
    """
    source = iter(tasks)
    left = len(tasks) if n_tasks is None else n_tasks  # type: ignore[arg-type]
    pending: dict[Future[Any], tuple[Task, ...]] = {}
    timed: set[Future[Any]] = set()
    size = block_tasks
    task_seconds: float | None = None

    def send(n: int, *, probe: bool = False) -> bool:
        nonlocal left
        block = tuple(itertools.islice(source, n))
        if not block:
            return False
        left -= len(block)
        fn = _timed_block if probe else run_block
        if watch is None:
            fut = pool.submit(fn, block)
        else:
            expected = None if task_seconds is None else task_seconds * len(block)
            fut = watch.submit(fn, block, expected)
        pending[fut] = block
        if probe:
            timed.add(fut)
        return True

    def top_up() -> None:
        while size is not None and len(pending) < AHEAD_PER_WORKER * n_workers and send(size):
            pass

    try:  # from the first send on: an error or an interrupt cancels what was sent
        if size is None:
            for _ in range(n_workers):
                send(PROBE_TASKS, probe=True)
        top_up()
        while pending:
            timeout = None if watch is None else watch.every
            done, _ = wait(pending, timeout=timeout, return_when=FIRST_COMPLETED)
            if watch is not None:
                watch.check()
            for fut in done:
                block = pending.pop(fut)
                if fut in timed:
                    tables, seconds = fut.result()
                    task_seconds = seconds[-1] if task_seconds is None else task_seconds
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
