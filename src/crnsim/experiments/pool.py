"""The local process pool: workers that die with their parent, and retries when one dies.

A dead worker breaks a ``ProcessPoolExecutor``; :func:`run_local` then sends the unfinished
tasks to a fresh pool, at most POOL_RETRIES times, so that nothing is lost or doubled.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.blocks import run_blocks, unfinished
from crnsim.experiments.grid import Task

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
