"""What is measured at every update period, and the summaries of a run.

Summaries over time are means over update periods of the per-period value (periods without
any track skipped), as in the paper's time-averaged figures; the peak age is the mean over
all age resets of all tracks (Eq. PAoI).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim.fusion_center import FusionCenter, Update
from crnsim.targets import TargetHistory

FloatArray = npt.NDArray[np.float64]

#: Threshold (m) of the summary ``frac_under_5m``.
SUMMARY_THRESHOLD = 5.0


class Recorder:
    """Collects the per-period measurements of one run into tidy tables."""

    def __init__(self, n_nodes: int, n_periods: int) -> None:
        self.n_nodes = n_nodes
        self.rows: dict[str, list[Any]] = {
            k: []
            for k in (
                "t", "cpi", "n_targets", "n_tracks", "n_missed", "n_unobservable",
                "mean_age", "mean_error", "frac_under_5m", "n_available", "n_reports",
                "n_started", "n_retired", "selected", "available",
            )
        }  # fmt: skip
        self.errors: list[tuple[np.ndarray, ...]] = []
        self.peaks: list[tuple[np.ndarray, ...]] = []
        self.times_selected = np.zeros(n_nodes, dtype=np.int64)
        self.times_available = np.zeros(n_nodes, dtype=np.int64)

    def record(
        self,
        upd: Update,
        fc: FusionCenter,
        truth: TargetHistory,
        n_targets: int,
        n_unobservable: int,
    ) -> None:
        """Measure the FC against ground truth after step 8 of update period ``upd.t``."""
        ids = upd.active_ids
        tracked_live = ids[truth.alive_at(ids, upd.cpi)]
        true_pos = truth.position[truth.rows_at(tracked_live, upd.cpi)]
        diff = fc.state[tracked_live, :2] - true_pos
        err = np.hypot(diff[:, 0], diff[:, 1])
        ages = fc.age[tracked_live]
        n_missed = n_targets - tracked_live.size
        r = self.rows
        r["t"].append(upd.t)
        r["cpi"].append(upd.cpi)
        r["n_targets"].append(int(n_targets))
        r["n_tracks"].append(int(ids.size))
        r["n_missed"].append(n_missed)
        r["n_unobservable"].append(int(n_unobservable))
        r["mean_age"].append(float(upd.ages.mean()) if ids.size else np.nan)
        r["mean_error"].append(float(err.mean()) if err.size else np.nan)
        r["frac_under_5m"].append(float((err < SUMMARY_THRESHOLD).mean()) if err.size else np.nan)
        r["n_available"].append(int(upd.available.sum()))
        r["n_reports"].append(upd.n_reports)
        r["n_started"].append(upd.n_started)
        r["n_retired"].append(upd.n_retired)
        r["selected"].append(upd.selected.tolist())
        r["available"].append(np.flatnonzero(upd.available).tolist())
        self.times_selected[upd.selected] += 1
        self.times_available += upd.available
        t = np.full(err.size, upd.t)
        self.errors.append((t, tracked_live, err, ages))
        self.peaks.append((np.full(upd.peak_ids.size, upd.t), upd.peak_ids, upd.peak_ages))

    def tables(self) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
        """periods, errors, peaks and per-node tables."""
        periods = pd.DataFrame(self.rows)
        int_cols = [c for c in periods.columns if c.startswith("n_") or c in ("t", "cpi")]
        periods[int_cols] = periods[int_cols].astype(np.int64)
        errors = _stack(self.errors, ("t", "track_id", "error", "age"), ("int", "int", "f", "f"))
        peaks = _stack(self.peaks, ("t", "track_id", "peak_age"), ("int", "int", "f"))
        n_periods = max(len(periods), 1)
        nodes = pd.DataFrame(
            {
                "node": np.arange(self.n_nodes),
                "times_selected": self.times_selected,
                "times_available": self.times_available,
                "frac_selected": self.times_selected / n_periods,
                "frac_available": self.times_available / n_periods,
            }
        )
        return periods, errors, peaks, nodes


def _stack(
    parts: list[tuple[Any, ...]], names: tuple[str, ...], kinds: tuple[str, ...]
) -> pd.DataFrame:
    cols = {}
    for i, (name, kind) in enumerate(zip(names, kinds, strict=True)):
        arrays = [p[i] for p in parts]
        dtype = np.int64 if kind == "int" else np.float64
        cols[name] = np.concatenate(arrays).astype(dtype) if arrays else np.zeros(0, dtype)
    return pd.DataFrame(cols)


def error_ecdf(errors: pd.DataFrame, thresholds: npt.ArrayLike) -> FloatArray:
    """Time-averaged fraction of active tracks whose error is under each threshold.

    For each update period, the fraction of its (live-target) FC tracks with error < x;
    then the mean over update periods that have any such track. Returns (len(thresholds),).
    """
    x = np.asarray(thresholds, dtype=np.float64)
    if errors.empty:
        return np.full(x.shape, np.nan)
    order = np.argsort(errors["t"].to_numpy(), kind="stable")
    t = errors["t"].to_numpy()[order]
    err = errors["error"].to_numpy()[order]
    start = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    counts = np.diff(np.r_[start, t.size])
    under = np.add.reduceat((err[:, None] < x[None, :]).astype(np.int64), start, axis=0)
    frac = under / counts[:, None]
    return frac.mean(axis=0)


def summarize(periods: pd.DataFrame, peaks: pd.DataFrame) -> dict[str, float]:
    """A run's headline numbers."""

    def mean(col: str) -> float:
        v = periods[col].to_numpy(dtype=np.float64)
        v = v[~np.isnan(v)]
        return float(v.mean()) if v.size else float("nan")

    return {
        "mean_error": mean("mean_error"),
        "frac_under_5m": mean("frac_under_5m"),
        "mean_age": mean("mean_age"),
        "mean_peak_age": float(peaks["peak_age"].mean()) if len(peaks) else float("nan"),
        "mean_missed": mean("n_missed"),
    }
