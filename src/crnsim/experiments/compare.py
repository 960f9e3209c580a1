"""``crnsim compare``: the standard comparison suite of selection policies (docs/policies.md).

The suite is a set of named scenarios, each the paper's defaults with one change
(:data:`SUITE`). :func:`suite_grid` turns scenarios and policies into one
:class:`~crnsim.experiments.grid.Grid` (a scenario is a grid point), run by the same runner
and store as ``crnsim sweep`` (:func:`~crnsim.experiments.runner.run_grid`): every policy and
scenario of one run index gets the same seed, so the policies of a scenario face the same
targets and measurements (common random numbers), and differences from ``aoi`` can be paired
run by run. :func:`leaderboard` reduces the per-run table to one row per (scenario, policy,
metric): the mean with its 95% Student-t interval across runs, the paired difference from
``aoi`` with its paired 95% interval, and the rank. :func:`run_compare` does it all and writes
the outputs (:mod:`crnsim.experiments.leaderboard`).

The suite and its grid are in :mod:`crnsim.experiments.suite`, the statistics in
:mod:`crnsim.experiments.ranking`; this module runs them and gathers their names.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import Grid, PolicyLike, Task
from crnsim.experiments.ranking import (
    COMPARE_METRICS,
    FULL_NOTE,
    GROUND_TRUTH_NOTE,
    LEADERBOARD_COLUMNS,
    REFERENCE,
    leaderboard,
    mean_interval,
    policy_notes,
)
from crnsim.experiments.runner import (
    BLOCK_SECONDS,
    default_workers,
    grid_folder,
    resolve_backend,
    run_grid,
    where_it_runs,
)
from crnsim.experiments.suite import (
    QUICK,
    SUITE,
    SuiteScenario,
    builtin_policies,
    load_scenario_file,
    runs_table,
    scenario_column,
    select_scenarios,
    suite_grid,
)

__all__ = [
    "COMPARE_METRICS",
    "FULL_NOTE",
    "GROUND_TRUTH_NOTE",
    "LEADERBOARD_COLUMNS",
    "QUICK",
    "REFERENCE",
    "SUITE",
    "Counter",
    "SuiteScenario",
    "builtin_policies",
    "leaderboard",
    "load_scenario_file",
    "mean_interval",
    "policy_notes",
    "run_compare",
    "runs_table",
    "scenario_column",
    "select_scenarios",
    "suite_grid",
]


@dataclass
class Counter:
    """Simulations run in this session (the rest came from the store)."""

    simulations: int = 0
    tasks: list[str] = field(default_factory=list)

    def __call__(self, task: Task, table: pd.DataFrame) -> None:
        self.simulations += len(table)


def run_compare(
    out: Path,
    *,
    policies: Sequence[PolicyLike] = (),
    scenarios: Sequence[str] = (),
    scenario_files: Sequence[str | Path] = (),
    runs: int = 50,
    seed: int = 0,
    resume: bool = False,
    workers: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    quick: bool = False,
    block_seconds: float = BLOCK_SECONDS,
    progress: bool = True,
    force: bool = False,
    on_start: Callable[[Grid], None] | None = None,
) -> dict[str, Any]:
    """Run the suite and write the leaderboard into ``out``.

    ``policies`` default to every built-in policy (:func:`builtin_policies`); ``scenarios``
    to the whole :data:`SUITE` (unless only ``scenario_files`` are given). ``workers``,
    ``resume``, ``backend``, ``scheduler`` and ``block_seconds`` are those of
    :func:`crnsim.experiments.run_grid`. Everything is checked before any work: a bad
    scenario, file, policy or ``runs`` is a ConfigError and nothing is written.
    ``force`` starts over in an ``out`` that holds results (as for ``crnsim sweep``); ``out``
    is locked while the suite runs and the new files replace the old ones in one step.
    ``on_start(grid)`` is called once the input is checked, before the first simulation.

    Writes ``leaderboard.parquet``, ``runs.parquet``, ``leaderboard.md``,
    ``leaderboard.html`` and a figure per metric (``<metric>.png`` and ``.pdf``).
    """
    from crnsim.experiments.leaderboard import write_leaderboard
    from crnsim.provenance import code_provenance
    from crnsim.status import step

    t0 = time.perf_counter()  # wall times are of the whole call, checks to last file

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be a positive integer, got {runs!r}")
    chosen = select_scenarios(scenarios, scenario_files)
    grid = suite_grid(
        chosen, list(policies) or builtin_policies(), runs=runs, seed=seed, quick=quick
    )
    grid.validate()
    backend = resolve_backend(backend, scheduler, workers=workers)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    n_workers = None if scheduler is not None else workers or default_workers()
    where = where_it_runs(backend, scheduler, n_workers)
    if on_start is not None:
        on_start(grid)
    counter = Counter()
    load0 = _load()
    opts: dict[str, Any] = dict(workers=n_workers, backend=backend, scheduler=scheduler)
    with grid_folder(
        grid, out, resume=resume, force=force, block_seconds=block_seconds, **opts
    ) as folder:
        table = run_grid(
            grid,
            out=folder,
            resume=resume,
            block_seconds=block_seconds,
            progress=progress,
            on_result=counter,
            **opts,
        )
        with step("ranking the policies: the leaderboard's tables", enabled=progress):
            runs_df = runs_table(table, grid, chosen)
            runs_df.attrs["crnsim"] = code_provenance()  # in runs.parquet's metadata
            board = leaderboard(runs_df, notes=policy_notes(grid.policies))
        wall = time.perf_counter() - t0
        total = len(runs_df)
        loaded = total - counter.simulations
        provenance = {
            **code_provenance(),
            "root_seed": seed,
            "runs": grid.runs,
            "n_cpi": None,  # per scenario: see the definitions
            "simulations": total,
            "machine": _machine(),
            "workers": where,
            "wall_time": round(wall, 1),
            "simulations_per_second": round(counter.simulations / wall, 2) if wall > 0 else None,
            "load_average": f"{load0} at the start, {_load()} at the end (1 minute)",
            "resumed": (
                f"yes: {loaded} of {total} simulations loaded from an earlier session"
                if resume and loaded
                else "no"
            ),
            "quick": quick,
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        }
        provenance.pop("n_cpi")
        with step("writing the leaderboard and a figure per metric", enabled=progress):
            files = write_leaderboard(
                folder.stage(),
                board=board,
                runs=runs_df,
                scenarios=chosen,
                grid=grid,
                provenance=provenance,
                quick=quick,
            )
    files = [folder.path / f.name for f in files]
    return {
        "out": folder.path,
        "leaderboard": board,
        "runs": runs_df,
        "grid": grid,
        "scenarios": chosen,
        "provenance": provenance,
        "files": files,
        "wall_time": time.perf_counter() - t0,
        "simulated": counter.simulations,
        "where": where,
    }


def _machine() -> str:
    from crnsim.tables import machine

    return machine()


def _load() -> str:
    """The 1-minute load average, or '?' where the OS does not tell."""
    import os

    try:
        return f"{os.getloadavg()[0]:.1f}"
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        return "?"
