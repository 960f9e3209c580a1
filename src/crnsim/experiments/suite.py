"""The suite of ``crnsim compare`` (docs/policies.md): its named scenarios (:data:`SUITE`,
and a user's from scenario files), its default policies, and the one grid they make.

:func:`suite_grid` turns scenarios and policies into one :class:`~crnsim.experiments.grid.Grid`
(a scenario is a grid point); :func:`runs_table` names each run's scenario again.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import METRICS, Grid, PolicyLike, policy_key
from crnsim.experiments.ranking import REFERENCE
from crnsim.policies import label, resolve
from crnsim.presets import SUITE, SuiteScenario
from crnsim.scenario import Scenario, read_toml

#: ``--quick``: at most this many runs of this many CPIs per (scenario, policy).
QUICK = {"runs": 5, "n_cpi": 500}

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def builtin_policies() -> list[str]:
    """Every built-in policy name of the registry (not entry points), in registry order.

    A name is built in when its factory is defined in crnsim itself, so policies added to
    crnsim appear here on their own; a user's ``register`` or an entry point does not.
    """
    from crnsim.policies.registry import builtin_names

    return builtin_names()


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
        sc = Scenario.from_mapping(doc)  # sections, dotted keys and a preset too
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    default = Scenario().to_dict()
    changes = {k: v for k, v in sc.to_dict().items() if k not in default or v != default[k]}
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
    seen: dict[str, SuiteScenario] = {}  # by their changes: linear in the scenarios
    for a in chosen:
        b = seen.setdefault(_changes_key(a.changes), a)
        if b is not a:
            raise ConfigError(f"{a.source}: scenario {a.name!r} is the same as scenario {b.name!r}")
    return chosen


def _changes_key(changes: dict[str, Any]) -> str:
    """A scenario's changes as a string, equal for equal changes (2 and 2.0 alike)."""
    return json.dumps({k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                       for k, v in changes.items()}, sort_keys=True, default=str)  # fmt: skip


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
    ref = policy_key(REFERENCE, resolve(REFERENCE))
    for k, p in enumerate(pols):  # "AOI" or "aoi:greedy-matching" is the reference itself
        if isinstance(p, str) and p.strip() != REFERENCE and _key(p) == ref:
            pols[k] = REFERENCE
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
    first: dict[str, int] = {}
    for i, point in enumerate(points):  # rows are told apart by their point's fields
        other = first.setdefault(_changes_key(point), i)
        if other != i:
            raise ConfigError(
                f"scenario {scenarios[i].name!r}: the same as scenario "
                f"{scenarios[other].name!r} with --quick"
            )
    return Grid(base=base, points=points, policies=pols, runs=runs, seed=seed)


def _key(spec: str) -> str | None:
    """:func:`policy_key` of a spec, or None if it does not resolve (refused later)."""
    try:
        return policy_key(spec, resolve(spec))
    except ConfigError:
        return None


def scenario_column(table: pd.DataFrame, grid: Grid, names: Sequence[str]) -> list[str]:
    """The scenario name of each row of ``run_grid(grid)`` (point ``i`` is ``names[i]``).

    Rows are matched on the point fields (distinct for distinct scenarios).
    """
    from crnsim.experiments.runner import point_value

    fields = sorted({k for p in grid.points for k in p})
    by_values = {
        tuple(_missing_as_none(point_value(grid, i, f)) for f in fields): name
        for i, name in enumerate(names)
    }
    keys = zip(*(table[f].tolist() for f in fields), strict=True) if fields else None
    if keys is None:
        return [names[0]] * len(table)
    return [by_values[tuple(_missing_as_none(v) for v in k)] for k in keys]


def _missing_as_none(value: Any) -> Any:
    """None for an option a point's kinds lack, however the table holds it (None or NaN)."""
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def runs_table(table: pd.DataFrame, grid: Grid, scenarios: Sequence[SuiteScenario]) -> pd.DataFrame:
    """``runs.parquet``: one row per run, as ``crnsim sweep`` writes, led by ``scenario``;
    ``budget`` is the scenario's C (the mean load every policy of it is held to; M δ Δt, a
    float, for a rate capacity)."""
    fields = sorted({k for p in grid.points for k in p})
    out = table[[*fields, "policy", "run", "seed", *METRICS]].copy()
    names = [s.name for s in scenarios]
    out.insert(0, "scenario", scenario_column(table, grid, names))
    budgets = {name: _budget(grid.scenario(i)) for i, name in enumerate(names)}
    whole = all(float(b).is_integer() for b in budgets.values())
    out["budget"] = out["scenario"].map(budgets).astype(np.int64 if whole else np.float64)
    return out


def _budget(sc: Scenario) -> float:
    """The mean reports per period a scenario's capacity allows: C, or M δ Δt for a rate."""
    return sc.components.capacity.budget(sc.n_nodes, sc.dt)
