"""Tidy tables from per-run results: means with 95% intervals, mean ECDFs, mean curves.

Generic helpers below both the Monte Carlo runner's users (``crnsim sweep``) and the
paper's reproduction (:mod:`crnsim.paper`): they know rows of a runs table, not figures.
Every interval is a 95% confidence interval of a mean across runs (Student's t).
"""

from __future__ import annotations

import math
import os
import platform
import time
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd


def t975(n: int) -> float:
    """The 97.5% quantile of Student's t with n − 1 degrees of freedom (NaN for n < 2)."""
    from scipy import stats  # deferred: scipy.stats is slow to import

    return float(stats.t.ppf(0.975, n - 1)) if n > 1 else math.nan


def mean_ci(values: npt.ArrayLike, axis: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over ``axis`` and its 95% confidence interval (t distribution); NaNs ignored.

    Returns
    -------
    tuple of ndarray
        ``mean``, ``low``, ``high``; with one value the interval is the mean itself.
    """
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    n = np.sum(~np.isnan(v), axis=axis)
    # The spread of one value is undefined: its interval is the mean itself, and numpy's
    # warnings about it (and about empty columns) are not the user's concern.
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(v, axis=axis)
        sem = np.nanstd(v, axis=axis, ddof=1) / np.sqrt(n)
    half = np.where(n > 1, stats.t.ppf(0.975, np.maximum(n - 1, 1)) * sem, 0.0)
    return mean, mean - half, mean + half


def ecdf_table(
    rows: pd.DataFrame, by: str, thresholds: npt.ArrayLike | None = None
) -> pd.DataFrame:
    """Mean ECDF with its CI per value of ``by``: ``by``, threshold, fraction, ci_low, ci_high.

    Parameters
    ----------
    rows
        One row per run with ``by`` and ``ecdf`` (the run's ECDF at ``thresholds``).
    by
        The grouping column (``"capacity"``, ``"policy"``, a sweep's combination).
    thresholds
        Error thresholds (m) of the ``ecdf`` lists; by default those of the runner,
        :data:`crnsim.experiments.THRESHOLDS`.
    """
    if thresholds is None:
        from crnsim.experiments import THRESHOLDS

        thresholds = THRESHOLDS
    th = np.asarray(thresholds, dtype=np.float64)
    parts = []
    for key, g in rows.groupby(by, sort=False):
        curves = np.array(g["ecdf"].tolist(), dtype=np.float64)
        mean, lo, hi = mean_ci(curves)
        parts.append(
            pd.DataFrame(
                {
                    by: key,
                    "threshold": th,
                    "fraction": mean,
                    "ci_low": np.clip(lo, 0.0, 1.0),
                    "ci_high": np.clip(hi, 0.0, 1.0),
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def series_table(rows: pd.DataFrame, by: str, columns: dict[str, str]) -> pd.DataFrame:
    """Per-period means over runs, up to the shortest run: ``by``, t, then ``columns``.

    ``columns`` maps a per-run curve column (a list per row, e.g. ``mean_age_t``) to the name
    of its mean in the result.
    """
    parts = []
    for key, g in rows.groupby(by, sort=False):
        n = int(g["n_periods"].min())
        table = {by: key, "t": np.arange(1, n + 1)}
        for src, dst in columns.items():
            table[dst] = np.nanmean(np.array([s[:n] for s in g[src]], dtype=np.float64), axis=0)
        parts.append(pd.DataFrame(table))
    return pd.concat(parts, ignore_index=True)


def machine() -> str:
    """A one-line description of this machine."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{platform.machine()}, {cores} cores, {platform.system()} {platform.release()}"


def provenance(
    *, root_seed: int, runs: int, wall_time: float, workers: int | str, **extra: Any
) -> dict[str, Any]:
    """Version, source digest, commit (from a git checkout), seed, runs, wall time and the
    machine of a set of runs; ``extra`` follows."""
    from crnsim.provenance import code_provenance

    return {
        **code_provenance(),
        "root_seed": root_seed,
        "runs": runs,
        "wall_time": round(wall_time, 1),
        "machine": machine(),
        "workers": workers,
        **extra,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
