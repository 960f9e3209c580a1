"""The leaderboard's statistics (``crnsim compare``): one row per (scenario, policy, metric)
of a runs table, with the mean and its 95% Student-t interval across runs, the paired
difference from the reference policy (``aoi``) with its paired 95% interval, and the ranks,
overall and among the feasible policies (:func:`policy_notes` says which are bounds).
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim.errors import ConfigError
from crnsim.experiments.grid import PolicyLike
from crnsim.policies import label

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
OVER_BUDGET_NOTE = "over budget"

#: A policy whose mean load (reports the FC took per period, averaged over runs) exceeds
#: the scenario's budget C by more than this fraction is over budget: marked, never ranked
#: among the feasible policies.
BUDGET_TOLERANCE = 0.02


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
    "load",
    "load_sd",
    "budget",
    "over_budget",
)


def over_budget(load: float, budget: float) -> bool:
    """Whether a mean load exceeds the budget C by more than BUDGET_TOLERANCE."""
    return bool(load > budget * (1.0 + BUDGET_TOLERANCE))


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

    ``load`` is the mean over runs of each run's mean load (``mean_load``: the reports the
    FC took per period), ``load_sd`` the mean of each run's standard deviation over periods
    (``load_sd``), ``budget`` the scenario's C (column ``budget`` of ``runs``; NaN if it
    has none). ``over_budget``: ``load`` exceeds the budget by more than
    BUDGET_TOLERANCE; such a policy gets the note ``over budget`` (unless it has one), so it
    is neither ranked among the feasible policies nor ``best``.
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
            load = _mean(own, "mean_load")
            budget = _mean(own, "budget")
            over = over_budget(load, budget)
            note = notes.get(str(policy), "") or (OVER_BUDGET_NOTE if over else "")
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
                        "note": note,
                        "load": load,
                        "load_sd": _mean(own, "load_sd"),
                        "budget": budget,
                        "over_budget": over,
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


def _mean(table: pd.DataFrame, column: str) -> float:
    """The mean of a column's non-NaN values (NaN without the column or values)."""
    if column not in table.columns:
        return math.nan
    values = table[column].to_numpy(dtype=np.float64)
    values = values[~np.isnan(values)]
    return float(values.mean()) if values.size else math.nan
