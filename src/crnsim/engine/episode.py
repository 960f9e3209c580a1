"""One run driven from outside, one update period at a time.

:class:`Episode` is the engine turned inside out: instead of calling a policy, it hands
out each update period's :class:`~crnsim.policies.View` and waits for the selection. It runs
the very code :func:`crnsim.simulate` runs for a Python policy (``FCRun.views``), so driving
it with a built-in policy's choices reproduces ``simulate``'s tables exactly. This is what
the Gymnasium environment (:mod:`crnsim.envs`) steps.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.engine.loop import FCRun
from crnsim.nodes import NodeStage
from crnsim.policies.base import Reports, View
from crnsim.scenario import Scenario
from crnsim.targets import simulate_targets

IntArray = npt.NDArray[np.intp]


class _Outside:
    """The stand-in policy of an episode: selections come from outside."""

    def select(self, view: View, rng: np.random.Generator) -> IntArray:  # pragma: no cover
        raise RuntimeError("an Episode's selections come from Episode.step")


class Episode:
    """One run of ``scenario`` with ``seed``, stepped from outside.

    >>> import crnsim
    >>> ep = crnsim.engine.episode.Episode(crnsim.Scenario(n_cpi=100), seed=1)
    >>> view = ep.reset()
    >>> while view is not None:
    ...     view = ep.step(list(range(view.capacity)))
    >>> ep.result().periods["t"].iloc[-1] == ep.n_periods
    True

    Attributes
    ----------
    n_periods : int
        Update periods in the run.
    truth : TargetHistory
        The ground truth (for rewards and metrics; never shown to a policy).
    """

    def __init__(self, scenario: Scenario, seed: int, *, name: str = "agent") -> None:
        from crnsim.simulation import prepare, streams

        sc, _ = prepare(scenario, _Outside())
        self.scenario, self.seed, self.name = sc, seed, name
        rng = streams(seed)
        self.truth = simulate_targets(sc, rng["scene"])
        is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
        self.stage = NodeStage(sc, self.truth, is_update, rng["noise"])
        self.n_periods = int(self.stage.update_cpis.size)
        self.run = FCRun(
            sc, _Outside(), rng["policy"], self.stage.tracks, self.truth.n_targets,
            self.n_periods, nodes=self.truth.nodes,
        )  # fmt: skip
        self.run.name = name
        self.run.keep_reports = True  # reports(): what the last period's nodes sent
        self._views: Generator[View, Any, None] | None = None
        self.period = -1  # 0-based index of the period whose view is out

    def _all_views(self) -> Generator[View, Any, None]:
        for block in self.stage:
            yield from self.run.views(block)

    def reset(self) -> View | None:
        """The first update period's view (None if the run has no update period)."""
        if self._views is not None:
            raise RuntimeError("Episode.reset: an episode runs once; make a new one")
        self._views = self._all_views()
        view = next(self._views, None)
        self.period = 0 if view is not None else self.n_periods
        return view

    def step(self, selection: npt.ArrayLike) -> View | None:
        """Apply ``selection`` (C distinct node indices) to the current period; return the
        next period's view, or None after the last one."""
        if self._views is None or self.period >= self.n_periods:
            raise RuntimeError("Episode.step: call reset() first, and stop at the last period")
        try:
            view = self._views.send(selection)
        except StopIteration:
            view = None
        self.period += 1
        return view

    def reports(self) -> Reports | None:
        """What the selected nodes reported in the last period applied (None before any)."""
        return self.run.last_reports

    def period_tracks(self, i: int) -> tuple[IntArray, Any, Any]:
        """Ids (J,), ages (J,) and position estimates (J, 2) of the FC's active tracks after
        period ``i`` (0-based), from the record."""
        rec = self.run.rec
        used = int(rec.used[0])
        rows = rec.track_period[:used]
        lo, hi = np.searchsorted(rows, [i, i + 1])
        return rec.track_id[lo:hi], rec.track_age[lo:hi], rec.track_pos[lo:hi]

    def result(self) -> Any:
        """The :class:`~crnsim.RunResult` of the periods run so far (all of them at the end)."""
        from crnsim.metrics import raw_record
        from crnsim.simulation import _result

        done = max(min(self.period, self.n_periods), 0)
        rec = self.run.finish()
        rec = rec._replace(
            selected=rec.selected[:done], available=rec.available[:done], counts=rec.counts[:done]
        )
        raw = raw_record(self.stage.update_cpis[:done], rec)
        return _result(
            self.scenario,
            self.truth,
            self.stage.update_cpis[:done],
            self.name,
            raw,
            self.seed,
            None,
        )
