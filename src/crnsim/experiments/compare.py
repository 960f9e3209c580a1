"""``crnsim compare``: the standard comparison suite of selection policies (EXTENSIONS.md §6).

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
"""

from __future__ import annotations

import contextlib
import copy
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import METRICS, Grid, PolicyLike, Task
from crnsim.experiments.runner import (
    BLOCK_SECONDS,
    default_workers,
    grid_folder,
    resolve_backend,
    run_grid,
)
from crnsim.policies import available, label, lookup
from crnsim.scenario import Scenario, read_toml


@dataclass(frozen=True)
class SuiteScenario:
    """A named scenario of the suite: overrides of the paper's defaults, and why."""

    name: str
    changes: dict[str, Any]
    stresses: str
    source: str = "suite"  # or the scenario file it was read from

    def scenario(self) -> Scenario:
        return Scenario(**self.changes)


#: The standard suite (EXTENSIONS.md §6): the paper's defaults (Table I, C = 5, 2,000 CPIs)
#: with one change each.
SUITE: dict[str, SuiteScenario] = {
    s.name: s
    for s in (
        SuiteScenario("paper", {}, "the paper's setting"),
        SuiteScenario("tight", {"capacity": 2}, "severe bandwidth limit"),
        SuiteScenario("maneuvering", {"turn_prob": 0.05}, "frequent turns"),
        SuiteScenario("dense", {"birth_rate": 0.3}, "many targets"),
        SuiteScenario("sparse", {"observe_prob": 0.1}, "few nodes see each target"),
        SuiteScenario(
            "large", {"n_nodes": 60, "capacity": 10, "birth_rate": 0.4}, "a larger network"
        ),
        SuiteScenario("poor-sensors", {"variance_scale": 10.0}, "noisy nodes"),
    )
}

#: The metrics compared, in table order, with their display name and better direction.
COMPARE_METRICS: dict[str, tuple[str, str]] = {
    "mean_gospa": ("mean GOSPA (m)", "lower"),
    "mean_error": ("mean error (m)", "lower"),
    "frac_under_5m": ("tracks under 5 m", "higher"),
    "mean_age": ("mean age Δ", "lower"),
    "mean_peak_age": ("mean peak age", "lower"),
    "mean_missed": ("missed targets", "lower"),
}

#: The policy every other is compared with, run by run.
REFERENCE = "aoi"

#: What makes a policy a bound rather than a feasible policy (see :func:`policy_notes`).
GROUND_TRUTH_NOTE = "uses ground truth"
FULL_NOTE = "polls all M nodes"


def policy_notes(policies: Sequence[PolicyLike]) -> dict[str, str]:
    """A note for each policy that is a bound, not a feasible policy, by label: one with
    ``uses_ground_truth`` (``oracle``) or the ``full`` baseline (C = M)."""
    from crnsim.policies import Full, resolve

    notes = {}
    for policy in policies:
        obj = resolve(copy.deepcopy(policy) if not isinstance(policy, str | type) else policy)
        if getattr(obj, "uses_ground_truth", False):
            notes[label(policy)] = GROUND_TRUTH_NOTE
        elif isinstance(obj, Full):
            notes[label(policy)] = FULL_NOTE
    return notes


#: ``--quick``: at most this many runs of this many CPIs per (scenario, policy).
QUICK = {"runs": 5, "n_cpi": 500}

#: Columns of ``leaderboard.parquet``.
LEADERBOARD_COLUMNS = (
    "scenario",
    "policy",
    "metric",
    "better",
    "n_runs",
    "mean",
    "ci_low",
    "ci_high",
    "diff",
    "diff_low",
    "diff_high",
    "diff_excludes_0",
    "rank",
    "rank_feasible",
    "best",
    "note",
)

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def builtin_policies() -> list[str]:
    """Every built-in policy name of the registry (not entry points), in registry order.

    A name is built in when its factory is defined in crnsim itself, so policies added to
    crnsim appear here on their own; a user's ``register`` or an entry point does not.
    """
    names = []
    for name in available():
        try:
            entry = lookup(name)
        except ConfigError:  # a broken entry point is not a built-in
            continue
        if getattr(entry.factory, "__module__", "").startswith("crnsim."):
            names.append(name)
    return names


def load_scenario_file(path: str | Path) -> SuiteScenario:
    """A user's scenario from a TOML file of Scenario fields (top level or ``[scenario]``).

    Its name is the file's ``name`` key, else the file's stem; an optional ``stresses`` key
    describes it. Raises :class:`ConfigError` naming the file and the bad key.
    """
    p = Path(path)
    doc = dict(read_toml(p))
    name = doc.pop("name", p.stem)
    stresses = doc.pop("stresses", f"from {p.name}")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(
            f"{p}: field 'name': must be letters, digits, '-', '_' or '.', got {name!r}"
        )
    if not isinstance(stresses, str):
        raise ConfigError(f"{p}: field 'stresses': must be a string")
    if "scenario" in doc and isinstance(doc["scenario"], dict):
        extra = set(doc) - {"scenario"}
        if extra:
            raise ConfigError(f"{p}: unknown top-level key {sorted(extra)[0]!r}")
        doc = doc["scenario"]
    try:
        sc = Scenario(**doc)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    default = Scenario().model_dump()
    changes = {k: v for k, v in sc.model_dump().items() if v != default[k]}
    return SuiteScenario(name, changes, stresses, source=str(p))


def select_scenarios(
    names: Sequence[str] = (), files: Sequence[str | Path] = ()
) -> list[SuiteScenario]:
    """The scenarios to run: ``names`` from the suite (all of it if neither is given) and
    one per scenario file, in that order. Raises ConfigError on an unknown name, a file that
    reuses a name, or two scenarios that are the same."""
    chosen: list[SuiteScenario] = []
    for name in names or (list(SUITE) if not files else []):
        key = name.strip().lower()
        if key not in SUITE:
            raise ConfigError(f"unknown scenario {name!r} (choose from {', '.join(SUITE)})")
        if SUITE[key] not in chosen:
            chosen.append(SUITE[key])
    for path in files:
        sc = load_scenario_file(path)
        if sc.name.lower() in SUITE or any(c.name == sc.name for c in chosen):
            raise ConfigError(
                f"{path}: scenario name {sc.name!r} is already taken; set another 'name'"
            )
        chosen.append(sc)
    for i, a in enumerate(chosen):
        for b in chosen[:i]:
            if a.changes == b.changes:
                raise ConfigError(
                    f"{a.source}: scenario {a.name!r} is the same as scenario {b.name!r}"
                )
    return chosen


def suite_grid(
    scenarios: Sequence[SuiteScenario],
    policies: Sequence[PolicyLike],
    *,
    runs: int,
    seed: int = 0,
    quick: bool = False,
) -> Grid:
    """One grid: a point per scenario, the policies (``aoi`` first, added if missing).

    With ``quick``, runs are at most QUICK["runs"] and CPIs at most QUICK["n_cpi"].
    """
    pols = list(policies)
    if REFERENCE not in [label(p) for p in pols]:
        pols.insert(0, REFERENCE)
    points = [dict(s.changes) for s in scenarios]
    base = Scenario()
    if quick:
        runs = min(runs, QUICK["runs"])
        base = Scenario(n_cpi=QUICK["n_cpi"])
        for point in points:
            if point.get("n_cpi", math.inf) > QUICK["n_cpi"]:
                point.pop("n_cpi", None)
    for i, point in enumerate(points):  # rows are told apart by their point's fields
        if point in points[:i]:
            other = scenarios[points.index(point)].name
            raise ConfigError(
                f"scenario {scenarios[i].name!r}: the same as scenario {other!r} with --quick"
            )
    return Grid(base=base, points=points, policies=pols, runs=runs, seed=seed)


def scenario_column(table: pd.DataFrame, grid: Grid, names: Sequence[str]) -> list[str]:
    """The scenario name of each row of ``run_grid(grid)`` (point ``i`` is ``names[i]``).

    Rows are matched on the point fields (distinct for distinct scenarios).
    """
    fields = sorted({k for p in grid.points for k in p})
    by_values = {
        tuple(p.get(f, getattr(grid.base, f)) for f in fields): name
        for p, name in zip(grid.points, names, strict=True)
    }
    keys = zip(*(table[f].tolist() for f in fields), strict=True) if fields else None
    if keys is None:
        return [names[0]] * len(table)
    return [by_values[tuple(k)] for k in keys]


def mean_interval(values: npt.ArrayLike) -> tuple[int, float, float, float]:
    """``(n, mean, low, high)``: the mean of the non-NaN values and its 95% Student-t
    interval, mean ± t(0.975, n − 1) · s / √n (NaN bounds for fewer than 2 values)."""
    from crnsim.tables import t975

    v = np.asarray(values, dtype=np.float64)
    v = v[~np.isnan(v)]
    n = int(v.size)
    if n == 0:
        return 0, math.nan, math.nan, math.nan
    mean = float(v.mean())
    if n < 2:
        return n, mean, math.nan, math.nan
    half = t975(n) * float(v.std(ddof=1)) / math.sqrt(n)
    return n, mean, mean - half, mean + half


def leaderboard(
    runs: pd.DataFrame,
    *,
    reference: str = REFERENCE,
    metrics: Sequence[str] = tuple(COMPARE_METRICS),
    notes: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """One row per (scenario, policy, metric) of a runs table (LEADERBOARD_COLUMNS).

    ``runs`` has ``scenario``, ``policy``, ``run`` and the metrics, one row per run. Rows
    keep the order of first appearance of scenarios and policies. ``mean``, ``ci_low`` and
    ``ci_high`` are the mean across runs and its 95% Student-t interval; ``diff``,
    ``diff_low`` and ``diff_high`` the mean of the per-run differences from ``reference``
    (policy − reference, paired by run index, which is valid under common random numbers)
    and its paired 95% interval; ``diff_excludes_0`` whether that interval excludes 0.
    ``rank`` is 1 for the best mean of a (scenario, metric), lower being better except for
    ``better == "higher"`` (``frac_under_5m``); ties share the lower rank. ``note`` says
    what makes a policy a bound rather than a feasible policy (``notes`` by label, default
    :func:`policy_notes` of the table's policies: ``oracle`` uses ground truth, ``full``
    polls every node); ``rank_feasible`` ranks the
    policies without a note only (NA for the bounds), and ``best`` marks its rank 1.
    """
    missing = {"scenario", "policy", "run", *metrics} - set(runs.columns)
    if missing:
        raise ConfigError(f"runs table: missing column {sorted(missing)[0]!r}")
    if notes is None:  # from the labels; one that no longer resolves gets no note
        notes = {}
        for name in dict.fromkeys(runs["policy"]):
            with contextlib.suppress(ConfigError):
                notes.update(policy_notes([str(name)]))
    rows = []
    for scenario, sg in runs.groupby("scenario", sort=False):
        if reference not in set(sg["policy"]):
            raise ConfigError(f"scenario {scenario!r}: no runs of the reference {reference!r}")
        ref = sg[sg["policy"] == reference].set_index("run")
        for policy, pg in sg.groupby("policy", sort=False):
            own = pg.set_index("run")
            if not own.index.is_unique:
                raise ConfigError(f"scenario {scenario!r}, policy {policy!r}: a run twice")
            for metric in metrics:
                n, mean, lo, hi = mean_interval(own[metric].to_numpy())
                paired = own[metric].sub(ref[metric]).dropna()  # aligned on run index
                _, diff, dlo, dhi = mean_interval(paired.to_numpy())
                rows.append(
                    {
                        "scenario": scenario,
                        "policy": policy,
                        "metric": metric,
                        "better": COMPARE_METRICS.get(metric, ("", "lower"))[1],
                        "n_runs": n,
                        "mean": mean,
                        "ci_low": lo,
                        "ci_high": hi,
                        "diff": diff,
                        "diff_low": dlo,
                        "diff_high": dhi,
                        "diff_excludes_0": bool(dlo > 0 or dhi < 0),  # NaN bounds: False
                        "note": notes.get(str(policy), ""),
                    }
                )
    table = pd.DataFrame(rows)
    ranks = []
    for _, g in table.groupby(["scenario", "metric"], sort=False):
        ascending = g["better"].iloc[0] != "higher"
        ranks.append(g["mean"].rank(method="min", ascending=ascending, na_option="keep"))
    table["rank"] = pd.concat(ranks).reindex(table.index).astype("Int64")
    feasible = table[table["note"] == ""]
    ranks = []
    for _, g in feasible.groupby(["scenario", "metric"], sort=False):
        ascending = g["better"].iloc[0] != "higher"
        ranks.append(g["mean"].rank(method="min", ascending=ascending, na_option="keep"))
    table["rank_feasible"] = (
        pd.concat(ranks).reindex(table.index).astype("Int64") if ranks else pd.NA
    )
    table["rank_feasible"] = table["rank_feasible"].astype("Int64")
    table["best"] = (table["rank_feasible"] == 1).fillna(False).astype(bool)
    return table[list(LEADERBOARD_COLUMNS)]


def runs_table(table: pd.DataFrame, grid: Grid, scenarios: Sequence[SuiteScenario]) -> pd.DataFrame:
    """``runs.parquet``: one row per run, as ``crnsim sweep`` writes, led by ``scenario``."""
    fields = sorted({k for p in grid.points for k in p})
    out = table[[*fields, "policy", "run", "seed", *METRICS]].copy()
    out.insert(0, "scenario", scenario_column(table, grid, [s.name for s in scenarios]))
    return out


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
    if scheduler is not None:
        where = f"the Dask cluster at {scheduler}"
    elif backend == "dask":
        where = f"{n_workers} Dask worker{'s' if n_workers != 1 else ''}"
    else:
        where = f"{n_workers} worker{'s' if n_workers != 1 else ''}"
    if on_start is not None:
        on_start(grid)
    counter = Counter()
    load0 = _load()
    t0 = time.perf_counter()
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
        wall = time.perf_counter() - t0
        runs_df = runs_table(table, grid, chosen)
        board = leaderboard(runs_df, notes=policy_notes(grid.policies))
        total = len(runs_df)
        loaded = total - counter.simulations
        provenance = {
            "version": _version(),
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
        "wall_time": wall,
        "simulated": counter.simulations,
        "where": where,
    }


def _version() -> str:
    from crnsim import __version__

    return __version__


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
