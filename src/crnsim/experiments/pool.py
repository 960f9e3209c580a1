"""The local process pool: workers that die with their parent, leave nothing running, and are
replaced when they die or stall.

Each worker runs in its own process group, so that at shutdown every process a worker left
(a policy that forks in ``select``, its children's children too, unless they leave the
group themselves) is killed with the group. A dead worker breaks a ``ProcessPoolExecutor``;
:func:`run_local` then sends the unfinished tasks to a fresh pool, at most POOL_RETRIES
times, so that nothing is lost or doubled.

A worker that holds a block and makes no progress (its process group uses no CPU) for
STALL_SECONDS, or STALL_FACTOR times the block's expected time if that is longer, is
stalled (a SIGSTOPped worker, a policy waiting forever): it is killed and its block runs
again on a fresh pool; a block that stalls a second time stops the command with one line.
Progress is CPU time, not the clock, so a long task that computes is never taken for a
stall (Linux; elsewhere a block of known expected time is judged by the clock).
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.blocks import run_blocks, unfinished
from crnsim.experiments.grid import Task

#: Fresh local pools started after workers died or stalled, before a sweep gives up.
POOL_RETRIES = 3
#: Seconds without progress after which a worker holding a block is stalled (at least).
STALL_SECONDS = 120.0
#: ... or this many times the block's expected duration (from the timed first blocks).
STALL_FACTOR = 20.0
#: Seconds between two looks at the workers.
WATCH_SECONDS = 2.0
#: Seconds workers get to exit at shutdown before they are killed.
EXIT_SECONDS = 10.0

#: In a worker: the pipe on which it says which block it starts.
_STARTED: Any = None


def note(message: str) -> None:
    """A one-line note on stderr (a capped option, a retry)."""
    print(f"crnsim: note: {message}", file=sys.stderr, flush=True)


def _worker_init(parent: int, started: Any = None) -> None:
    """Initializer of a local pool worker: its own process group, die with the parent, leave
    Ctrl-C to it.

    On Linux, prctl(PR_SET_PDEATHSIG, SIGKILL) makes the kernel kill the worker when its
    parent dies, even by SIGKILL; SIGINT is ignored, so that a Ctrl-C in the terminal reaches
    the parent only, which then stops the pool; SIGTERM ends the worker.
    """
    global _STARTED
    _STARTED = started
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)  # the parent ends the whole group at shutdown
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in (signal.SIGTERM, signal.SIGHUP):  # not the command line's handlers
        signal.signal(sig, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):  # pragma: no cover - no prctl
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _run_watched(token: int, fn: Callable[[Any], Any], block: Any) -> Any:
    """In a worker: say that block ``token`` starts here, then run it."""
    if _STARTED is not None:
        with contextlib.suppress(OSError, ValueError):
            _STARTED.send((token, os.getpid()))  # one small write: atomic among workers
    return fn(block)


class LocalPool(ProcessPoolExecutor):
    """A process pool whose workers die with this process, each in its own process group;
    it remembers every worker it started (:attr:`pids`)."""

    def __init__(self, n_workers: int) -> None:
        self.started, writer = multiprocessing.Pipe(duplex=False)
        super().__init__(
            max_workers=n_workers, initializer=_worker_init, initargs=(os.getpid(), writer)
        )
        self._writer = writer
        self.pids: set[int] = set()

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        fut = super().submit(fn, *args, **kwargs)
        self.pids.update(getattr(self, "_processes", None) or {})
        return fut


def local_pool(n_workers: int) -> LocalPool:
    """A local process pool whose workers die with this process."""
    return LocalPool(n_workers)


def close_pool(pool: ProcessPoolExecutor, *, kill: bool) -> None:
    """Shut ``pool`` down, then end every process left in its workers' process groups.

    With ``kill`` (an error, an interrupt, a stall), its workers are stopped now; otherwise
    they get EXIT_SECONDS to exit (a stopped worker never would) before they are killed.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    if kill:
        for proc in procs:
            if proc.is_alive():
                proc.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + EXIT_SECONDS
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
    pool.shutdown(wait=True)
    for pid in getattr(pool, "pids", ()):
        with contextlib.suppress(OSError):
            os.killpg(pid, signal.SIGKILL)  # a policy's children, grandchildren included
    for conn in (getattr(pool, "started", None), getattr(pool, "_writer", None)):
        if conn is not None:
            conn.close()


def _processes() -> tuple[dict[int, int], dict[int, str]] | None:
    """CPU time (clock ticks, children's included) of each process group, and the state of
    each process, from /proc; None where there is no /proc."""
    cpu: dict[int, int] = {}
    state: dict[int, str] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return None
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        group = int(fields[2])
        cpu[group] = cpu.get(group, 0) + sum(int(x) for x in fields[11:15])
        state[int(entry)] = fields[0].decode()
    return cpu, state


class StallWatch:
    """Finds stalled workers of local pools (see the module's doc string); one per grid, so
    that it counts the stalls of each task across fresh pools."""

    def __init__(self) -> None:
        self.stalls: dict[str, int] = {}
        self.reason: str | None = None
        self.every = WATCH_SECONDS
        self._tokens = itertools.count()

    def attach(self, pool: LocalPool) -> None:
        """Watch ``pool`` from now on."""
        self.pool = pool
        self.blocks: dict[int, tuple[Future[Any], tuple[Task, ...], float | None]] = {}
        self.running: dict[int, list[Any]] = {}  # token -> [pid, cpu, time of progress]
        self.stopped: dict[int, float] = {}  # idle worker -> when it was first seen stopped
        self.last = time.monotonic()

    def submit(
        self, fn: Callable[[Any], Any], block: tuple[Task, ...], expected: float | None
    ) -> Future[Any]:
        """Send ``block`` to the pool, to be watched; ``expected``: its expected seconds."""
        token = next(self._tokens)
        fut = self.pool.submit(_run_watched, token, fn, block)
        self.blocks[token] = (fut, block, expected)
        return fut

    def check(self) -> None:
        """Kill a stalled worker (its pool then breaks and :func:`run_local` starts a fresh
        one); ConfigError if its block stalled before."""
        now = time.monotonic()
        if now - self.last > 3 * WATCH_SECONDS:  # this process was not running: start over
            for entry in self.running.values():
                entry[2] = now
            self.stopped.clear()
        self.last = now
        while self.pool.started.poll():
            token, pid = self.pool.started.recv()
            if token in self.blocks:
                self.running[token] = [pid, None, now]
        for token in [t for t, (fut, _, _) in self.blocks.items() if fut.done()]:
            del self.blocks[token]
            self.running.pop(token, None)
        seen = _processes()
        for token, entry in self.running.items():
            _, block, expected = self.blocks[token]
            if seen is not None and seen[0].get(entry[0]) != entry[1]:
                entry[1], entry[2] = seen[0].get(entry[0]), now  # it computed: progress
                continue
            if seen is None and expected is None:
                continue  # no CPU times here, and no expected time: never judged
            limit = max(STALL_SECONDS, STALL_FACTOR * (expected or 0.0))
            if now - entry[2] > limit:
                self._stalled(entry[0], block, limit)
        if seen is None:
            return
        busy = {entry[0] for entry in self.running.values()}
        for pid in self.pool.pids - busy:  # a stopped idle worker may hold the task queue
            if seen[1].get(pid) != "T":
                self.stopped.pop(pid, None)
            elif now - self.stopped.setdefault(pid, now) > STALL_SECONDS:
                self.reason = f"a worker was stopped for {STALL_SECONDS:.0f} s"
                _kill_group(pid)

    def _stalled(self, pid: int, block: tuple[Task, ...], limit: float) -> None:
        names = [task.name for task in block]
        _kill_group(pid)
        again = [n for n in names if self.stalls.get(n)]
        for n in names:
            self.stalls[n] = self.stalls.get(n, 0) + 1
        if again:
            raise ConfigError(
                f"task {again[0]} stalled twice: its worker made no progress for {limit:.0f} "
                "s each time (a policy that waits forever?); the finished runs are kept: run "
                "the same command with --resume to continue"
            )
        self.reason = f"a worker made no progress for {limit:.0f} s and was killed"


def _kill_group(pid: int) -> None:
    with contextlib.suppress(OSError):
        os.killpg(pid, signal.SIGKILL)
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)


def run_local(
    tasks: Sequence[Task],
    finished: Callable[[Task, pd.DataFrame], None],
    results: dict[str, pd.DataFrame],
    n_workers: int,
    block_seconds: float,
    block_tasks: int | None,
) -> None:
    """Run the tasks not in ``results`` on a local pool; if a worker dies or stalls, run what
    is left on a fresh pool.

    A dead worker breaks a ProcessPoolExecutor (every pending block fails with
    BrokenProcessPool); the tasks not finished are sent again to a new pool, at most
    POOL_RETRIES times. ``finished`` takes each task once, so nothing is lost or doubled.
    """
    watch = StallWatch()
    for attempt in range(POOL_RETRIES + 1):
        n_left = len(tasks) - len(results)
        if not n_left:
            return
        if attempt:
            why = watch.reason or "a worker process died"
            note(
                f"{why}; running the {n_left} unfinished tasks on a fresh pool (retry "
                f"{attempt} of {POOL_RETRIES})"
            )
        watch.reason = None
        pool = local_pool(n_workers)
        watch.attach(pool)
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
                watch=watch,
            )
            broken = False
        except BrokenProcessPool:
            continue
        finally:
            close_pool(pool, kill=broken)
    if len(tasks) > len(results):
        raise ConfigError(
            f"worker processes died or stalled {POOL_RETRIES + 1} times (out of memory?); the "
            "finished runs are kept: run the same command with --resume to continue"
        )
