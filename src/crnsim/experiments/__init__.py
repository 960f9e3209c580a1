"""Monte Carlo experiments: a grid of scenario points × policies × runs, in parallel.

The package follows the data flow of a sweep:

``grid``
    :class:`Grid` (points × policies × runs), its :class:`Task` s, run seeds, sweep files.
``store``
    :class:`Store`: finished tasks on disk, for ``resume``.
``runner``
    :func:`run_grid`: tasks in blocks on a local process pool (or any Executor), progress.
``dask``
    the Dask backend (``backend="dask"``; imported only when asked for).
``sweep``
    :func:`~crnsim.experiments.sweep.run_sweep`: ``crnsim sweep``'s tables and plots (imported
    on its own: it draws figures).
"""

from crnsim.experiments.grid import (
    METRICS,
    SERIES,
    SWEEP_KEYS,
    THRESHOLDS,
    Grid,
    Task,
    load_sweep,
    make_tasks,
    policy_digest,
    run_seed,
)
from crnsim.experiments.runner import (
    BACKENDS,
    BLOCK_SECONDS,
    BLOCKS_PER_WORKER,
    PROBE_TASKS,
    Progress,
    assemble,
    block_size,
    default_workers,
    make_blocks,
    resolve_backend,
    run_block,
    run_blocks,
    run_grid,
    run_task,
)
from crnsim.experiments.store import Store

__all__ = [
    "BACKENDS",
    "BLOCKS_PER_WORKER",
    "BLOCK_SECONDS",
    "METRICS",
    "PROBE_TASKS",
    "SERIES",
    "SWEEP_KEYS",
    "THRESHOLDS",
    "Grid",
    "Progress",
    "Store",
    "Task",
    "assemble",
    "block_size",
    "default_workers",
    "load_sweep",
    "make_blocks",
    "make_tasks",
    "policy_digest",
    "resolve_backend",
    "run_block",
    "run_blocks",
    "run_grid",
    "run_seed",
    "run_task",
]
