"""Monte Carlo experiments: a grid of scenario points × policies × runs, in parallel.

Every run r of a grid has one seed, derived from the root seed through the SeedSequence tree
(``SeedSequence(root, spawn_key=(r,))``), shared by every point and policy: so all of them
face the same targets and measurements (common random numbers), and the policy-independent
network of a run is computed once and reused by every fusion-center configuration of it.

Work is made of *tasks*, one per (network, run), and goes out to workers in *blocks* of
consecutive tasks, each a few seconds of work (:func:`block_size`), so that scheduling costs
little next to computing. Blocks come back as they finish, on a local process pool or a Dask
cluster (``backend="dask"``, :mod:`crnsim.distributed`). Each finished task is stored at once,
by this process, as a Parquet file in ``DIR/.store`` named after the task; ``resume=True``
skips the stored ones, so an interrupted sweep loses only the tasks in flight and, resumed,
ends with the same tables as an uninterrupted one. Results do not depend on the backend, the
number of workers, the block size or the order in which blocks finish: a task's table depends
on the task only, and :func:`assemble` takes each task once, in a fixed order.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crnsim import __version__
from crnsim.errors import ConfigError
from crnsim.io import write_atomic
from crnsim.policies import make_policy
from crnsim.scenario import Scenario
from crnsim.simulation import FC_FIELDS, prepare, run_fusion_center, simulate_network, streams

#: Error thresholds (m) at which per-run ECDFs are stored: 0 to 60 m by 0.25 m.
THRESHOLDS = np.round(np.arange(0.0, 60.0 + 1e-9, 0.25), 2)

#: Summary metrics stored per run.
METRICS = ("mean_error", "frac_under_5m", "mean_age", "mean_peak_age", "mean_missed")

#: Per-run series stored per update period t = 1, 2, …
SERIES = ("mean_age", "n_targets", "n_missed")


def run_seed(root: int, run: int) -> int:
    """The seed of run ``run`` of a grid with root seed ``root`` (fits in int64).

    ``crnsim.simulate(scenario, policy, seed=run_seed(root, run))`` reproduces that run.
    """
    child = np.random.SeedSequence(root, spawn_key=(run,))
    return int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def parse_policy(spec: str) -> tuple[str, str | None]:
    """``"aoi"`` → (aoi, None); ``"aoi:coverage"`` → (aoi, coverage). Validated."""
    name, _, method = spec.partition(":")
    make_policy(name, method or None)  # raises ConfigError naming a bad name or method
    return name, method or None


@dataclass(frozen=True)
class Grid:
    """An experiment: points (Scenario overrides) × policies × runs.

    Attributes
    ----------
    base : Scenario
        Fields fixed for the whole grid.
    points : list of dict
        Overrides of ``base``, one per grid point (e.g. ``[{"capacity": 2}, …]``).
    policies : list of str
        Policy specs, ``name`` or ``name:method`` (``aoi:coverage``).
    runs : int
        Runs per (point, policy).
    seed : int
        The root seed.
    pairs : list of (int, str) or None
        If given, only these (point index, policy) combinations are run, instead of the full
        product (the paper's figures are a union of two grids).
    """

    base: Scenario
    points: list[dict[str, Any]]
    policies: list[str]
    runs: int
    seed: int = 0
    pairs: list[tuple[int, str]] | None = None

    def combos(self) -> list[tuple[int, str]]:
        """The (point index, policy spec) combinations to run, in a fixed order."""
        if self.pairs is not None:
            return list(dict.fromkeys(self.pairs))
        return [(i, p) for i in range(len(self.points)) for p in self.policies]

    def scenario(self, i: int) -> Scenario:
        """The validated Scenario of point ``i``."""
        return self.base.replace(**self.points[i])

    def validate(self) -> None:
        """Raise ConfigError on a bad point, policy or run count."""
        if self.runs < 1:
            raise ConfigError(f"field 'runs': must be at least 1, got {self.runs}")
        if not self.points:
            raise ConfigError("field 'grid': no grid points")
        for i in range(len(self.points)):
            self.scenario(i)
        for _, spec in self.combos():
            parse_policy(spec)

    def fingerprint(self) -> str:
        """A hash of everything that determines the results (for --resume)."""
        doc = {
            "base": self.base.model_dump(),
            "points": self.points,
            "combos": self.combos(),
            "seed": self.seed,
            "version": __version__,
        }
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[
            :16
        ]


@dataclass(frozen=True)
class Task:
    """One run seed and every (point, policy) sharing one network."""

    group: int
    run: int
    seed: int
    base: dict[str, Any]
    members: tuple[tuple[int, dict[str, Any], str], ...]
    keep_errors: bool = False

    @property
    def name(self) -> str:
        return f"g{self.group:03d}-r{self.run:06d}"


def make_tasks(grid: Grid) -> list[Task]:
    """Tasks of a grid: combos grouped by their network (fields other than FC_FIELDS)."""
    groups: dict[str, list[tuple[int, dict[str, Any], str]]] = {}
    for i, spec in grid.combos():
        sc = grid.scenario(i).model_dump()
        key = json.dumps({k: v for k, v in sc.items() if k not in FC_FIELDS}, sort_keys=True)
        groups.setdefault(key, []).append((i, grid.points[i], spec))
    base = grid.base.model_dump()
    return [
        Task(g, r, run_seed(grid.seed, r), base, tuple(members))
        for r in range(grid.runs)
        for g, members in enumerate(groups.values())
    ]


def run_task(task: Task) -> pd.DataFrame:
    """Run one task; one row per (point, policy) with summaries and reduced curves."""
    rows = []
    network = None
    for point, overrides, spec in task.members:
        name, method = parse_policy(spec)
        sc, policy = prepare(Scenario(**{**task.base, **overrides}), make_policy(name, method))
        rng = streams(task.seed)
        if network is None:
            network = simulate_network(sc, rng)
        result = run_fusion_center(sc, *network, policy, rng["policy"], seed=task.seed)
        summary = result.summary()
        periods = result.periods
        rows.append(
            {
                "point": point,
                "policy": spec,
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
        Columns: the grid's point fields, ``policy``, ``run``, ``seed``, the METRICS,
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
    with ExitStack() as stack:
        n_workers = workers or default_workers()
        pool = executor
        if backend == "dask":  # connect first: a bad address must not touch the store
            from crnsim.distributed import dask_executor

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
    order = {combo: k for k, combo in enumerate(grid.combos())}
    table["_order"] = [order[(i, p)] for i, p in zip(table["point"], table["policy"], strict=True)]
    table = table.sort_values(["_order", "run"], kind="stable", ignore_index=True)
    return table.drop(columns=["_order", "point"])


SWEEP_KEYS = {"runs", "seed", "policies", "scenario", "grid"}


def load_sweep(path: str | Path) -> Grid:
    """Read a sweep file; raise :class:`ConfigError` naming the file and the bad key.

    The file holds ``runs``, ``seed``, ``policies``, a table ``[scenario]`` of fixed Scenario
    fields and a table ``[grid]`` whose keys are Scenario fields with lists of values; the
    sweep is their product (in the file's order, last key varying fastest).
    """
    import itertools

    from crnsim.scenario import read_toml

    doc = read_toml(path)

    def bad(msg: str) -> ConfigError:
        return ConfigError(f"{path}: {msg}")

    unknown = set(doc) - SWEEP_KEYS
    if unknown:
        raise bad(f"unknown key {sorted(unknown)[0]!r} (expected {', '.join(sorted(SWEEP_KEYS))})")
    runs = doc.get("runs", 20)
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise bad(f"field 'runs': must be a positive integer, got {runs!r}")
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise bad(f"field 'seed': must be a non-negative integer, got {seed!r}")
    policies = doc.get("policies", ["aoi"])
    if (
        not isinstance(policies, list)
        or not policies
        or not all(isinstance(p, str) for p in policies)
    ):
        raise bad("field 'policies': must be a non-empty list of policy names")
    scenario = doc.get("scenario", {})
    grid = doc.get("grid", {})
    for name, table in (("scenario", scenario), ("grid", grid)):
        if not isinstance(table, dict):
            raise bad(f"field {name!r}: must be a table")
    for key, values in grid.items():
        if key not in Scenario.model_fields:
            raise bad(f"field 'grid.{key}': unknown Scenario field")
        if key in scenario:
            raise bad(f"field 'grid.{key}': also fixed in [scenario]")
        if not isinstance(values, list) or not values:
            raise bad(f"field 'grid.{key}': must be a non-empty list of values")
    try:
        base = Scenario(**scenario)
    except ConfigError as exc:
        raise bad(str(exc).replace("field '", "field 'scenario.", 1)) from None
    keys = list(grid)
    points: list[dict[str, Any]] = [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())
    ]
    for point in points:
        try:
            base.replace(**point)
        except ConfigError as exc:
            raise bad(str(exc).replace("field '", "field 'grid.", 1)) from None
    for spec in policies:
        try:
            parse_policy(spec)
        except ConfigError as exc:
            raise bad(f"field 'policies': {exc}") from None
    return Grid(base=base, points=points or [{}], policies=list(policies), runs=runs, seed=seed)
