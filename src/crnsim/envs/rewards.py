"""The environment's rewards: one update period's summary, scored exactly as the periods table
of a run scores it, and the reports a step passes on in its ``info``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.gospa import gospa_per_period
from crnsim.metrics import SUMMARY_THRESHOLD, TrackRows, track_errors
from crnsim.policies.base import Reports

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]

#: Accepted ``reward`` arguments: minus the period's GOSPA, mean error or mean age.
REWARDS = ("gospa", "error", "age")


class PeriodScorer:
    """The summary of one update period of an episode, as the periods table has it: the
    same compiled reductions (:func:`crnsim.metrics.track_errors`,
    :func:`crnsim.gospa.gospa_per_period`) over that period's tracks alone, so every value
    equals the table's bit for bit (a test checks it)."""

    def __init__(self, episode: Any) -> None:
        self.episode = episode
        self.truth = episode.truth.arrays
        self.cpis = episode.stage.update_cpis
        sc = episode.scenario
        self.c, self.p = float(sc.gospa_cutoff), float(sc.gospa_order)

    def __call__(self, i: int) -> dict[str, Any]:
        """Period ``i`` (0-based): t, cpi, n_tracks, gospa and its parts, mean_error,
        mean_age (NaN without a track on a live target, or without a track)."""
        ids, ages, pos = self.episode.period_tracks(i)
        n = int(ids.shape[0])
        cpi = np.array([self.cpis[i]], dtype=np.intp)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        rows = TrackRows(np.zeros(n, dtype=np.intp), ids.astype(np.intp), pos, ages)
        _, _, sums = track_errors(cpi, rows, self.truth, SUMMARY_THRESHOLD)
        g = np.zeros((1, 4))
        gospa_per_period(cpi, self.truth, np.array([0, n], dtype=np.intp), pos, self.c, self.p, g)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_error = sums[0, 3] / sums[0, 1]
            mean_age = sums[0, 2] / sums[0, 0]
        return {
            "t": i + 1,
            "cpi": int(cpi[0]),
            "n_tracks": n,
            "gospa": float(g[0, 0]),
            "gospa_localisation": float(g[0, 1]),
            "gospa_missed": float(g[0, 2]),
            "gospa_false": float(g[0, 3]),
            "mean_error": float(mean_error),
            "mean_age": float(mean_age),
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
