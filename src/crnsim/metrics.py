"""What is measured at every update period, and the summaries of a run.

Summaries over time are means over update periods of the per-period value (periods without
any track skipped), as in the paper's time-averaged figures; the peak age is the mean over
all age resets of all tracks (Eq. PAoI).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim.engine.jit import njit
from crnsim.gospa import gospa_per_period
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: Threshold (m) of the summary ``frac_under_5m``.
SUMMARY_THRESHOLD = 5.0


@dataclass
class RawRecord:
    """What one run's fusion center recorded, before any reduction.

    Every table of :class:`crnsim.RunResult` is built from this by :func:`build_tables`, the
    same way whichever driver filled it.

    Attributes
    ----------
    cpi : (U,) int
        CPI of each update period t = 1 … U.
    selected : (U, W) int
        Nodes selected in each period, in the policy's order; −1 past |K[t]|.
    available : (U, M) bool
        The availability set of each period.
    counts : (U, 5) int
        Per period: reports, tracks started, tracks retired, ignored reports, |K[t]|.
    track_period, track_id : (A,) int
        One row per (period, active FC track) after step 8: period index (0-based), id.
    track_age : (A,) float
        Δ_j[t] of that track.
    track_pos : (A, 2) float
        The FC's position estimate of that track.
    peak_period, peak_id : (P,) int
        One row per age reset: period index and track id.
    peak_age : (P,) float
        The age the track had just before the reset.
    """

    cpi: IntArray
    selected: IntArray
    available: BoolArray
    counts: IntArray
    track_period: IntArray
    track_id: IntArray
    track_age: FloatArray
    track_pos: FloatArray
    peak_period: IntArray
    peak_id: IntArray
    peak_age: FloatArray


def raw_record(cpi: IntArray, rec: Any) -> RawRecord:
    """The :class:`RawRecord` of a fusion center's record (``crnsim.fusion_center.Record``)."""
    n_t, n_p = int(rec.used[0]), int(rec.used[1])
    return RawRecord(
        cpi=cpi,
        selected=rec.selected,
        available=rec.available,
        counts=rec.counts,
        track_period=rec.track_period[:n_t],
        track_id=rec.track_id[:n_t],
        track_age=rec.track_age[:n_t],
        track_pos=rec.track_pos[:n_t],
        peak_period=rec.peak_period[:n_p],
        peak_id=rec.peak_id[:n_p],
        peak_age=rec.peak_age[:n_p],
    )


def _row_lists(mask: BoolArray) -> list[list[int]]:
    """The column indices of the True entries of each row of a (U, M) mask, as lists."""
    rows, cols = np.nonzero(mask)
    bounds = np.searchsorted(rows, np.arange(mask.shape[0] + 1)).tolist()
    flat = cols.tolist()
    return [flat[bounds[i] : bounds[i + 1]] for i in range(mask.shape[0])]


#: A fusion center's recorded (period, track) rows, for compiled code.
TrackRows = namedtuple("TrackRows", "period ids pos age")


@njit
def track_errors(
    period_cpi: IntArray, rows: Any, truth: Any, threshold: float
) -> tuple[BoolArray, FloatArray, FloatArray]:
    """For each recorded (period, track) row: whether its target is live then, and the
    position error if so (``live``, ``err``); per period (``sums``, (U, 5)): the tracks, the
    live ones, the sum of the ages, the sum of the errors and the live ones with an error
    under ``threshold``. ``truth`` is the ground truth's :class:`~crnsim.targets.Truth`.

    The sums run in row order, as ``np.bincount`` adds its weights.
    """
    n = rows.ids.shape[0]
    live = np.zeros(n, dtype=np.bool_)
    err = np.zeros(n)
    sums = np.zeros((period_cpi.shape[0], 5))
    for r in range(n):
        u = rows.period[r]
        j = rows.ids[r]
        cpi = period_cpi[u]
        sums[u, 0] += 1.0
        sums[u, 2] += rows.age[r]
        if not (truth.first[j] <= cpi and cpi <= truth.last[j]):
            continue
        live[r] = True
        row = truth.rows_start[j] + (cpi - truth.first[j])
        dx = rows.pos[r, 0] - truth.position[row, 0]
        dy = rows.pos[r, 1] - truth.position[row, 1]
        e = math.sqrt(dx * dx + dy * dy)
        err[r] = e
        sums[u, 1] += 1.0
        sums[u, 3] += e
        if e < threshold:
            sums[u, 4] += 1.0
    return live, err, sums


def build_tables(
    raw: RawRecord, truth: TargetHistory, scenario: Scenario | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """The periods, errors, peaks, per-node and tracks tables of a run, vectorized (GOSPA
    with the scenario's cut-off and order; the defaults without one).

    ``errors`` holds the FC tracks whose target is live; ``tracks`` every FC track of every
    period, those of dead targets too (``false``: GOSPA's false tracks, error NaN), so that
    GOSPA can be recomputed from ``tracks`` and the truth."""
    u, m = raw.available.shape
    t = np.arange(1, u + 1)
    ids, period, age = raw.track_id, raw.track_period, raw.track_age
    truth_arrays = truth.arrays
    live, err, sums = track_errors(
        raw.cpi, TrackRows(period, ids, raw.track_pos, age), truth_arrays, SUMMARY_THRESHOLD
    )  # sums per period: tracks, live ones, Σ age, Σ error, live ones under 5 m
    all_err = err
    lid, lperiod, err = ids[live], period[live], err[live]
    n_tracks, n_live = sums[:, 0].astype(np.int64), sums[:, 1].astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_age = sums[:, 2] / n_tracks
        mean_error = sums[:, 3] / n_live
        frac_under = sums[:, 4] / n_live
    sc = scenario if scenario is not None else Scenario()
    load = raw.counts[:, 4] if raw.counts.shape[1] > 4 else np.full(u, raw.selected.shape[1])
    g = np.zeros((u, 4))
    gospa_per_period(
        np.ascontiguousarray(raw.cpi, dtype=np.intp), truth_arrays,
        np.searchsorted(period, np.arange(u + 1)).astype(np.intp),
        np.ascontiguousarray(raw.track_pos), float(sc.gospa_cutoff), float(sc.gospa_order), g,
    )  # fmt: skip
    n_targets = truth.count_per_cpi()[raw.cpi]
    unobservable = truth.coverage.uncovered[raw.cpi]
    periods = pd.DataFrame(
        {
            "t": t,
            "cpi": raw.cpi.astype(np.int64),
            "n_targets": n_targets.astype(np.int64),
            "n_tracks": n_tracks.astype(np.int64),
            "n_missed": (n_targets - n_live).astype(np.int64),
            "n_unobservable": unobservable.astype(np.int64),
            "mean_age": mean_age,
            "mean_error": mean_error,
            "frac_under_5m": frac_under,
            "gospa": g[:, 0],
            "gospa_localisation": g[:, 1],
            "gospa_missed": g[:, 2],
            "gospa_false": g[:, 3],
            "n_available": raw.available.sum(axis=1).astype(np.int64),
            "n_reports": raw.counts[:, 0].astype(np.int64),
            "n_started": raw.counts[:, 1].astype(np.int64),
            "n_retired": raw.counts[:, 2].astype(np.int64),
            "load": load.astype(np.int64),
            "selected": [
                row[:n] for row, n in zip(raw.selected.tolist(), load.tolist(), strict=True)
            ],
            "available": _row_lists(raw.available),
        }
    )
    pos = raw.track_pos[live]
    errors = pd.DataFrame(
        {"t": t[lperiod], "track_id": lid.astype(np.int64), "error": err, "age": age[live],
         "x": pos[:, 0], "y": pos[:, 1]}
    )  # fmt: skip
    tracks = pd.DataFrame(
        {"t": t[period], "track_id": ids.astype(np.int64), "false": ~live,
         "error": np.where(live, all_err, np.nan), "age": age,
         "x": raw.track_pos[:, 0], "y": raw.track_pos[:, 1]}
    )  # fmt: skip
    peaks = pd.DataFrame(
        {"t": t[raw.peak_period], "track_id": raw.peak_id.astype(np.int64),
         "peak_age": raw.peak_age}
    )  # fmt: skip
    picked = raw.selected.ravel()
    times_selected = np.bincount(picked[picked >= 0], minlength=m)
    times_available = raw.available.sum(axis=0)
    n_periods = max(u, 1)
    nodes = pd.DataFrame(
        {
            "node": np.arange(m),
            "times_selected": times_selected.astype(np.int64),
            "times_available": times_available.astype(np.int64),
            "frac_selected": times_selected / n_periods,
            "frac_available": times_available / n_periods,
            "push_rate": times_selected / n_periods,
        }
    )
    return periods, errors, peaks, nodes, tracks


def error_ecdf(errors: pd.DataFrame, thresholds: npt.ArrayLike) -> FloatArray:
    """Time-averaged fraction of active tracks whose error is under each threshold.

    For each update period, the fraction of its (live-target) FC tracks with error < x;
    then the mean over update periods that have any such track. Returns (len(thresholds),).
    """
    x = np.asarray(thresholds, dtype=np.float64)
    if errors.empty:
        return np.full(x.shape, np.nan)
    # Each row weighs 1/(its period's rows) / (periods): the ECDF at x is the total weight of
    # the rows with error < x, read off the cumulative weights in error order. This costs
    # O(R log R + T log R) for R rows and T thresholds, not O(R T).
    _, period, counts = np.unique(errors["t"].to_numpy(), return_inverse=True, return_counts=True)
    err = errors["error"].to_numpy(dtype=np.float64)
    order = np.argsort(err, kind="stable")
    weight = (1.0 / counts)[period.ravel()][order]
    cum = np.concatenate(([0.0], np.cumsum(weight)))
    below = np.searchsorted(err[order], x, side="left")  # rows with error < x (NaN sorts last)
    frac = np.where(below == err.size, 1.0, np.minimum(cum[below] / counts.size, 1.0))
    return np.where(np.isnan(x), 0.0, frac)


def summarize(periods: pd.DataFrame, peaks: pd.DataFrame) -> dict[str, float]:
    """A run's headline numbers (``mean_gospa`` is the one to compare policies by)."""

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
        "mean_gospa": mean("gospa"),
        "mean_load": mean("load"),
        "load_sd": float(periods["load"].std(ddof=0)) if len(periods) else float("nan"),
    }
