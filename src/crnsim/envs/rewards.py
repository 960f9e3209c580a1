"""The environment's rewards: one update period's summary, scored exactly as the periods table
of a run scores it, and the reports a step passes on in its ``info``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit
from crnsim.gospa import gospa_parts
from crnsim.policies.base import Reports

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]

#: Accepted ``reward`` arguments: minus the period's GOSPA, mean error or mean age.
REWARDS = ("gospa", "error", "age")


@njit
def period_summary(
    cpi: int,
    ids: IntArray,
    ages: FloatArray,
    pos: FloatArray,
    by_first: IntArray,
    first: IntArray,
    last: IntArray,
    rows_start: IntArray,
    position: FloatArray,
    c: float,
    p: float,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """One update period's gospa, localisation, missed, false, mean_error, mean_age into
    ``out`` (6,), reduced exactly as the periods table reduces them.

    The live targets are taken in :func:`crnsim.gospa.gospa_per_period`'s order (by first
    CPI, stably: ``by_first``) and scored by the same :func:`~crnsim.gospa.gospa_parts`; the
    means are sums in track order, as ``np.bincount`` sums them in ``build_tables``.
    """
    n_live = 0
    for a in range(by_first.shape[0]):
        j = by_first[a]
        if first[j] <= cpi and last[j] >= cpi:
            n_live += 1
    x = np.empty((n_live, 2))
    b = 0
    for a in range(by_first.shape[0]):
        j = by_first[a]
        if first[j] <= cpi and last[j] >= cpi:
            row = rows_start[j] + cpi - first[j]
            x[b, 0] = position[row, 0]
            x[b, 1] = position[row, 1]
            b += 1
    loc, missed, false, _ = gospa_parts(x, pos, c, p)
    out[0] = (loc + missed + false) ** (1.0 / p)
    out[1] = loc
    out[2] = missed
    out[3] = false
    total, n_err = 0.0, 0
    for a in range(ids.shape[0]):
        j = ids[a]
        if first[j] <= cpi and cpi <= last[j]:
            row = rows_start[j] + (cpi - first[j])
            dx = pos[a, 0] - position[row, 0]
            dy = pos[a, 1] - position[row, 1]
            total += np.sqrt(dx * dx + dy * dy)
            n_err += 1
    out[4] = total / n_err if n_err else np.nan
    age = 0.0
    for a in range(ages.shape[0]):
        age += ages[a]
    out[5] = age / ages.shape[0] if ages.shape[0] else np.nan


class PeriodScorer:
    """The summary of one update period of an episode, as the periods table has it
    (:func:`period_summary`; a test checks every value against the table, bit for bit)."""

    def __init__(self, episode: Any) -> None:
        self.episode = episode
        truth = episode.truth
        self.first = np.ascontiguousarray(truth.first, dtype=np.intp)
        self.last = np.ascontiguousarray(truth.last, dtype=np.intp)
        self.rows_start = np.ascontiguousarray(truth.rows_start, dtype=np.intp)
        self.position = np.ascontiguousarray(truth.position, dtype=np.float64)
        self.by_first = np.argsort(self.first, kind="mergesort").astype(np.intp)
        self.cpis = episode.stage.update_cpis
        sc = episode.scenario
        self.c, self.p = float(sc.gospa_cutoff), float(sc.gospa_order)
        self._out = np.zeros(6)

    def __call__(self, i: int) -> dict[str, Any]:
        """Period ``i`` (0-based): t, cpi, n_tracks, gospa and its parts, mean_error,
        mean_age (NaN without a track on a live target, or without a track)."""
        ids, ages, pos = self.episode.period_tracks(i)
        cpi = int(self.cpis[i])
        out = self._out
        period_summary(
            cpi, ids, ages, pos, self.by_first, self.first, self.last, self.rows_start,
            self.position, self.c, self.p, out,
        )  # fmt: skip
        return {
            "t": i + 1,
            "cpi": cpi,
            "n_tracks": int(ids.shape[0]),
            "gospa": float(out[0]),
            "gospa_localisation": float(out[1]),
            "gospa_missed": float(out[2]),
            "gospa_false": float(out[3]),
            "mean_error": float(out[4]),
            "mean_age": float(out[5]),
        }


#: The summary key each ``reward`` negates.
REWARD_KEY = {"gospa": "gospa", "error": "mean_error", "age": "mean_age"}


def reward_of(summary: dict[str, Any], reward: str) -> float:
    """Minus the summary's value for ``reward``; 0 where it is undefined (NaN: no track)."""
    value = summary[REWARD_KEY[reward]]
    return 0.0 if value != value else -value


class StepReports(Reports):
    """A period's :class:`~crnsim.policies.Reports` that compares by value (two steps of the
    same seed and actions give equal ``info``, as Gymnasium's checker requires)."""

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def of(cls, reports: Reports) -> StepReports:
        """The same reports, comparable by value."""
        return cls(
            reports.t,
            reports.selected,
            reports.node,
            reports.track_id,
            reports.variance,
            reports.n_tracks,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Reports):
            return NotImplemented
        return (
            self.t == other.t
            and self.n_tracks == other.n_tracks
            and all(
                np.array_equal(getattr(self, k), getattr(other, k))
                for k in ("selected", "node", "track_id", "variance")
            )
        )
