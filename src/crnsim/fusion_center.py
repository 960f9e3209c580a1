"""The fusion center: polling, selection, the visibility table, retirement, fusion and ages.

One :meth:`FusionCenter.update` is one update period of the paper's Algorithm 2. FC tracks
are indexed by target id (assignment is perfect and ids are never reused), so per-track
state and the visibility table are arrays over ids that only grow.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim import kalman
from crnsim.fusion import make_rule
from crnsim.nodes import NodeHistory
from crnsim.policies.base import (
    NOT_VISIBLE,
    UNKNOWN,
    VISIBLE,
    Reports,
    make_view,
    validate_selection,
)
from crnsim.scenario import Scenario

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]


@dataclass
class Update:
    """What happened in one update period (the raw material of the metrics)."""

    t: int
    cpi: int
    selected: IntArray
    available: BoolArray
    active_ids: IntArray
    """(J,) ids of the FC's active tracks after step 8."""
    ages: FloatArray
    """(J,) Δ_j[t] of those tracks."""
    peak_ids: IntArray
    """(p,) tracks whose age was reset to 1 in this period (new tracks excluded)."""
    peak_ages: FloatArray
    """(p,) the age each of them had just before the reset, Δ_j[t − 1]."""
    n_reports: int
    n_started: int
    n_retired: int
    n_ignored: int = 0
    """Report rows of tracks the FC had already retired (ignored; 0 in this model)."""


class FusionCenter:
    """The FC's state: active tracks, their fused estimates and ages, the visibility table.

    Attributes
    ----------
    active : (n_ids,) bool
        Active FC tracks (the paper's 𝒩̂).
    closed : (n_ids,) bool
        Tracks the FC has retired; reports of them are ignored (ids are never reused).
    state : (n_ids, 4)
        Fused estimates [x, y, vx, vy].
    cov : (n_ids, 3)
        Fused factored covariances.
    age : (n_ids,) float
        Δ_j of each track.
    visibility : (M, n_ids) int8
        The table: VISIBLE (𝒩_k,FC), NOT_VISIBLE (Ñ_k,FC) or UNKNOWN.
    variances : (M, n_ids) float
        Last reported variance per (node, track); NaN unless VISIBLE.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.rule = make_rule(scenario.fusion)
        self.n_ids = 0
        self.active: BoolArray = np.zeros(0, dtype=bool)
        self.closed: BoolArray = np.zeros(0, dtype=bool)
        self.state: FloatArray = np.zeros((0, 4))
        self.cov: FloatArray = np.zeros((0, 3))
        self.age: FloatArray = np.zeros(0)
        m = scenario.n_nodes
        self.visibility: npt.NDArray[np.int8] = np.zeros((m, 0), dtype=np.int8)
        self.variances: FloatArray = np.zeros((m, 0))
        self.active_ids: IntArray = np.zeros(0, dtype=np.intp)
        self.last_cpi = -1

    def _grow(self, n_ids: int) -> None:
        cap = self.active.shape[0]
        if n_ids <= cap:
            self.n_ids = max(self.n_ids, n_ids)
            return
        new = max(n_ids, 2 * cap, 64)
        pad = new - cap
        self.active = np.concatenate((self.active, np.zeros(pad, dtype=bool)))
        self.closed = np.concatenate((self.closed, np.zeros(pad, dtype=bool)))
        self.state = np.concatenate((self.state, np.zeros((pad, 4))))
        self.cov = np.concatenate((self.cov, np.zeros((pad, 3))))
        self.age = np.concatenate((self.age, np.zeros(pad)))
        m = self.visibility.shape[0]
        self.visibility = np.concatenate(
            (self.visibility, np.full((m, pad), UNKNOWN, dtype=np.int8)), axis=1
        )
        self.variances = np.concatenate((self.variances, np.full((m, pad), np.nan)), axis=1)
        self.n_ids = n_ids

    def update(
        self,
        *,
        t: int,
        cpi: int,
        available: BoolArray,
        policy: Any,
        rng: np.random.Generator,
        nodes: NodeHistory,
        snapshot: slice,
        n_ids: int,
    ) -> Update:
        """Run update period ``t`` after CPI ``cpi`` (Algorithm 2, MODEL.md steps 1–8).

        Parameters
        ----------
        available : (M,) bool
            The availability set 𝒜[t] from the nodes' flags.
        policy
            Object with ``select(view, rng)``; ``observe(reports)`` is called if present.
        nodes, snapshot
            The nodes' history, and the rows of its snapshot at the end of CPI ``cpi``.
        n_ids
            Number of target ids created so far (sizes the id-indexed arrays).
        """
        sc = self.scenario
        m = sc.n_nodes
        self._grow(n_ids)
        ids = self.active_ids
        elapsed = cpi - self.last_cpi if self.last_cpi >= 0 else 1
        self.last_cpi = cpi

        # 1-2. Poll and select, from what the FC knows only.
        view = make_view(
            t=t,
            cpi=cpi,
            capacity=sc.n_selected,
            available=available.copy(),
            track_ids=ids.copy(),
            ages=self.age[ids],
            visibility=self.visibility[:, ids],
            variances=self.variances[:, ids],
            scenario=sc,
        )
        selected = validate_selection(policy.select(view, rng), view, type(policy).__name__)
        chosen = np.zeros(m, dtype=bool)
        chosen[selected] = True

        # 4. Reports: every track each selected node holds.
        tracks = nodes.snap_track[snapshot]
        rows = snapshot.start + np.flatnonzero(chosen[nodes.node[tracks]])
        tracks = nodes.snap_track[rows]
        r_node, r_id = nodes.node[tracks], nodes.target[tracks]
        if sc.report_variance == "filter":
            r_var = nodes.snap_cov[rows, 0]
        else:
            r_var = nodes.variance[tracks]

        # 6. Retirement: a track a selected node reported before and no longer reports.
        sel_rows = np.flatnonzero(chosen)
        slot = np.full(m, -1, dtype=np.intp)
        slot[sel_rows] = np.arange(sel_rows.size)
        reported = np.zeros((sel_rows.size, self.n_ids), dtype=bool)
        reported[slot[r_node], r_id] = True
        before = self.visibility[sel_rows, : self.n_ids] == VISIBLE
        dropped = np.flatnonzero((before & ~reported).any(axis=0))
        if dropped.size:
            self.active[dropped] = False
            self.closed[dropped] = True
            self.visibility[:, dropped] = UNKNOWN
            self.variances[:, dropped] = np.nan

        # 5. (written below) Ñ_k,FC covers the tracks active before this period's new ones:
        # a track another node starts now stays UNKNOWN for node k, as in MODEL.md's order.
        known_ids = ids[self.active[ids]]

        # 7. Fusion of the reports of tracks still open; unknown ids start new tracks.
        keep = ~self.closed[r_id]
        n_ignored = int(keep.size - keep.sum())
        rows, r_node, r_id, r_var = rows[keep], r_node[keep], r_id[keep], r_var[keep]
        present = np.zeros(self.n_ids, dtype=bool)  # ids are small integers: no sort needed
        present[r_id] = True
        fused_ids = np.flatnonzero(present)
        group = np.cumsum(present)[r_id] - 1
        started = fused_ids[~self.active[fused_ids]]
        refreshed = fused_ids[self.active[fused_ids]]
        if fused_ids.size:
            pos, vel, cov = self.rule(
                group,
                fused_ids.size,
                nodes.snap_pos[rows],
                nodes.snap_vel[rows],
                nodes.snap_cov[rows],
            )
            self.state[fused_ids, :2], self.state[fused_ids, 2:] = pos, vel
            self.cov[fused_ids] = cov
        self.active[started] = True

        # 5. The visibility table: 𝒩_k,FC ← what node k reported, Ñ_k,FC ← the rest.
        self.active_ids = np.flatnonzero(self.active[: self.n_ids])
        self.visibility[np.ix_(sel_rows, known_ids)] = NOT_VISIBLE
        self.variances[np.ix_(sel_rows, known_ids)] = np.nan
        self.visibility[r_node, r_id] = VISIBLE
        self.variances[r_node, r_id] = r_var

        # 8. Ages; tracks not updated are held, or predicted forward.
        peak_ages = self.age[refreshed].copy()
        stale = self.active.copy()
        stale[fused_ids] = False
        stale_ids = np.flatnonzero(stale[: self.n_ids])
        self.age[stale_ids] += elapsed if sc.age_unit == "cpi" else 1.0
        self.age[fused_ids] = 1.0
        if sc.between_updates == "predict" and stale_ids.size:
            state, cov = self.state[stale_ids], self.cov[stale_ids]
            kalman.predict(state, cov, sc.dt, sc.process_noise, steps=elapsed)
            self.state[stale_ids], self.cov[stale_ids] = state, cov

        if hasattr(policy, "observe"):
            policy.observe(
                Reports(
                    t=t,
                    selected=selected,
                    node=r_node,
                    track_id=r_id,
                    variance=r_var,
                    n_tracks=int(self.active_ids.size),
                )
            )
        return Update(
            t=t,
            cpi=cpi,
            selected=selected,
            available=available.copy(),
            active_ids=self.active_ids,
            ages=self.age[self.active_ids],
            peak_ids=refreshed,
            peak_ages=peak_ages,
            n_reports=int(rows.size),
            n_started=int(started.size),
            n_retired=int(dropped.size),
            n_ignored=n_ignored,
        )
