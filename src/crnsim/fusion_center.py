"""The fusion center: polling, the visibility table, retirement, fusion and ages.

One update period of the paper's Algorithm 2 (steps 1–8 of docs/model.md) is three compiled steps:
:func:`poll` (step 1, the availability set), the policy's selection (step 2, in
:mod:`crnsim.policies`), and :func:`apply` (steps 3–8). :func:`gather` gives a policy what the
FC knows. The engine (:mod:`crnsim.engine`) calls these same functions whether the whole
period loop is compiled (a policy with compiled kernels) or driven from Python (any other).
:func:`apply` is a sequence of small compiled steps (:func:`lower_flags`,
:func:`report_rows`, :func:`retire`, :func:`group_reports`, :func:`fuse_reports`,
:func:`store_fused`, :func:`update_table`, :func:`merge_active`, :func:`advance_ages`),
inlined into it and each tested by hand.

FC tracks are indexed by target id (assignment is perfect and ids are never reused); the
active ones are kept in a compact, ascending list, so that every step costs in proportion to
the active tracks and the reports, never to every id ever seen.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim import kalman
from crnsim.codes import NOT_VISIBLE, UNKNOWN, VISIBLE
from crnsim.engine.jit import njit
from crnsim.fusion import CODES, fuse_groups
from crnsim.fusion.base import Fusion as _Rule
from crnsim.scenario import Scenario

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: The FC's state, id-indexed arrays and the compact list of active ids.
#:
#: active, closed : (N,) bool — active FC tracks (𝒩̂) and tracks retired (until reported again);
#: state (N, 4), cov (N, 3) — fused estimates and factored covariances; age (N,) — Δ_j;
#: visibility (N, M) int8 — VISIBLE (𝒩_k,FC), NOT_VISIBLE (Ñ_k,FC) or UNKNOWN, a track's
#: row contiguous; variances (N, M) — last reported variance, NaN unless VISIBLE;
#: ids (N,) — the active ids, ascending, ``ids[:counters[0]]``;
#: counters — (n_active, last update CPI);
#: last_selected (M,) — CPI of each node's last selection; cov_cpi (N,) — the CPI a track's
#: fused covariance refers to; the rest is scratch.
FCState = namedtuple(
    "FCState",
    "active closed state cov age visibility variances ids counters last_selected "
    "chosen reported fused was_active scratch_ids cov_cpi nodes",
)

CLOSEST = int(_Rule.CLOSEST)  #: the ``closest`` rule's code (rows ranked by distance)
#: Scalars of the FC, as one float array: see :func:`fc_params`.
P_NODES, P_FLAG_HOLD, P_FUSION, P_AGE_CPI, P_PREDICT, P_REPORT_FILTER, P_DT = range(7)
P_QPP, P_QPV, P_QVV = 7, 8, 9

#: The record of a run: per period (selected (U, W), −1 past |K[t]|; available (U, M);
#: counts (U, 5): reports, started, retired, ignored, |K[t]|); per (period, active track)
#: after step 8 (track_period, track_id, track_age, track_pos (A, 2)); per age reset (peak_period,
#: peak_id, peak_age); used = (track rows, peak rows) written.
Record = namedtuple(
    "Record",
    "selected available counts track_period track_id track_age track_pos "
    "peak_period peak_id peak_age used",
)

#: What the selected nodes reported in the last period (for ``observe``): node (R,),
#: track id (R,), variance (R,), and n = (rows, active tracks after the period).
Reports = namedtuple("Reports", "node track_id variance n")


def fc_params(sc: Scenario) -> FloatArray:
    """The FC's scalars as the float array the kernels take."""
    p = np.zeros(10)
    p[P_NODES] = sc.n_nodes
    p[P_FLAG_HOLD] = sc.flag_hold
    p[P_FUSION] = CODES[sc.fusion]
    p[P_AGE_CPI] = sc.age_unit == "cpi"
    p[P_PREDICT] = sc.between_updates == "predict"
    p[P_REPORT_FILTER] = sc.report_variance == "filter"
    p[P_DT] = sc.dt
    p[P_QPP], p[P_QPV], p[P_QVV] = kalman.noise_terms(sc.dt, sc.process_noise)
    return p


def new_state(n_nodes: int, n_ids: int, nodes: Any = None) -> Any:
    """An empty FC for ``n_ids`` target ids; ``nodes`` (M, 2) the nodes' positions (zeros
    on a network without positions)."""
    n = max(n_ids, 1)
    where = np.zeros((n_nodes, 2)) if nodes is None else np.array(nodes, dtype=np.float64)
    return FCState(
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.bool_),
        np.zeros((n, 4)),
        np.zeros((n, 3)),
        np.zeros(n),
        np.full((n, n_nodes), UNKNOWN, dtype=np.int8),
        np.full((n, n_nodes), np.nan),
        np.zeros(n, dtype=np.intp),
        np.array([0, -1], dtype=np.intp),
        np.full(n_nodes, -1, dtype=np.intp),
        np.zeros(n_nodes, dtype=np.bool_),
        np.zeros((n, n_nodes), dtype=np.bool_),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.intp),
        np.zeros(n, dtype=np.intp),
        where,
    )


def new_reports(n_snapshot: int) -> Any:
    """Scratch for one period's reports."""
    n = max(n_snapshot, 1)
    return Reports(np.zeros(n, np.intp), np.zeros(n, np.intp), np.zeros(n), np.zeros(2, np.intp))


@njit
def poll(fc: Any, last_event: IntArray, cpi: int, flag_hold: int, available: BoolArray) -> None:
    """Step 1: 𝒜[t] into ``available`` (M,).

    Algorithm 1's flag in closed form (docs/model.md): A_k is raised iff node k had an
    interesting CPI after its last selection and fewer than a_max CPIs ago. ``last_event``
    (M,) is each node's last interesting CPI.
    """
    for k in range(available.shape[0]):
        last = last_event[k]
        available[k] = (last > fc.last_selected[k]) and (cpi - last < flag_hold)


@njit
def gather(
    fc: Any,
    prm: FloatArray,
    cpi: int,
    ages: FloatArray,
    visibility: Any,
    variances: FloatArray,
    track_variance: FloatArray,
    predicted: bool = True,
) -> None:
    """What a policy sees: ages (J,), visibility (M, J), variances (M, J) and the FC's own
    position variance s_j predicted to CPI ``cpi`` (J,), of the active tracks, ascending.

    ``predicted=False`` skips s_j (left as is), for a compiled policy that does not read it.
    """
    dt, qpp, qpv, qvv = prm[P_DT], prm[P_QPP], prm[P_QPV], prm[P_QVV]
    scratch = np.empty((1, 3))
    state = np.zeros((1, 4))
    for jj in range(fc.counters[0]):
        j = fc.ids[jj]
        ages[jj] = fc.age[j]
        for k in range(visibility.shape[0]):
            visibility[k, jj] = fc.visibility[j, k]
            variances[k, jj] = fc.variances[j, k]
        if not predicted:
            continue
        for c in range(3):
            scratch[0, c] = fc.cov[j, c]
        for _ in range(cpi - fc.cov_cpi[j]):
            kalman.predict_row(state, scratch, 0, dt, qpp, qpv, qvv)
        track_variance[jj] = scratch[0, 0]


@njit
def gathered(fc: Any, prm: FloatArray, cpi: int, n_nodes: int, predicted: bool) -> Any:
    """:func:`gather` into fresh arrays: (ages, visibility, variances, track_variance)."""
    n_act = fc.counters[0]
    ages = np.empty(n_act)
    vis = np.empty((n_nodes, n_act), dtype=np.int8)
    var = np.empty((n_nodes, n_act))
    s_j = np.empty(n_act)
    gather(fc, prm, cpi, ages, vis, var, s_j, predicted)
    return ages, vis, var, s_j


@njit
def check_selection(selected: IntArray, n_nodes: int, chosen: BoolArray) -> int:
    """0 if ``selected`` is distinct nodes in [0, M); 1 if out of range, 2 if repeated."""
    for k in range(n_nodes):
        chosen[k] = False
    for c in range(selected.shape[0]):
        k = selected[c]
        if k < 0 or k >= n_nodes:
            return 1
        if chosen[k]:
            return 2
        chosen[k] = True
    return 0


@njit(inline=True)
def lower_flags(fc: Any, selected: IntArray, cpi: int, out: IntArray) -> None:
    """Step 3: the selected nodes' flags are lowered (a flag is in closed form: the CPI of
    the node's last selection is kept); ``fc.chosen`` marks K[t]; K[t] into ``out``."""
    for k in range(fc.chosen.shape[0]):
        fc.chosen[k] = False
    for c in range(selected.shape[0]):
        fc.chosen[selected[c]] = True
        fc.last_selected[selected[c]] = cpi
        out[c] = selected[c]


@njit(inline=True)
def report_rows(fc: Any, sn: Any, p: int, rows: IntArray) -> int:
    """Step 4: the snapshot rows of period ``p`` that the selected nodes report (every track
    each holds, in snapshot order) into ``rows``; returns how many. Marks ``fc.reported``."""
    n_rows = 0
    for row in range(sn.offsets[p], sn.offsets[p + 1]):
        if fc.chosen[sn.node_of[sn.track[row]]]:
            rows[n_rows] = row
            n_rows += 1
    for r in range(n_rows):
        trk = sn.track[rows[r]]
        fc.reported[sn.target_of[trk], sn.node_of[trk]] = True
    return n_rows


@njit(inline=True)
def retire(fc: Any, selected: IntArray) -> tuple[int, int]:
    """Step 6: an active track that a selected node had VISIBLE and no longer reports is
    retired (its table row cleared), unless another selected node reports it in this period
    (coverage that changes as targets move: the target left one node's view, not the
    scene; in the paper's model it never happens). The tracks kept are compacted to the
    front of ``fc.ids`` and marked ``was_active`` (step 5's Ñ). Returns (kept, retired)."""
    ids, m = fc.ids, fc.last_selected.shape[0]
    n_retired = 0
    n_known = 0
    for jj in range(fc.counters[0]):
        j = ids[jj]
        lost = False
        heard = False
        for c in range(selected.shape[0]):
            k = selected[c]
            if fc.reported[j, k]:
                heard = True
            elif fc.visibility[j, k] == VISIBLE:
                lost = True
        if lost and not heard:
            fc.active[j] = False
            fc.closed[j] = True
            n_retired += 1
            for k in range(m):
                fc.visibility[j, k] = UNKNOWN
                fc.variances[j, k] = np.nan
        else:
            ids[n_known] = j
            n_known += 1
            fc.was_active[j] = True
    return n_known, n_retired


@njit(inline=True)
def clear_reported(fc: Any, sn: Any, rows: IntArray, n_rows: int) -> None:
    """Undo :func:`report_rows`' marks (scratch for the next period)."""
    for r in range(n_rows):
        trk = sn.track[rows[r]]
        fc.reported[sn.target_of[trk], sn.node_of[trk]] = False


@njit(inline=True)
def group_reports(fc: Any, sn: Any, rows: IntArray, n_rows: int) -> tuple[int, Any]:
    """Step 7's grouping: returns (rows kept, the ids reported, ascending); every row is
    kept. Marks ``fc.fused``; ``fc.scratch_ids`` maps each reported id to its group (its
    place in the ascending ids). A retired id reported again starts a new track, as any id
    the FC lacks does (it is no longer ``closed``; in the paper's model it never happens)."""
    slot = fc.scratch_ids
    n_kept = 0
    n_groups = 0
    for r in range(n_rows):
        j = sn.target_of[sn.track[rows[r]]]
        fc.closed[j] = False
        rows[n_kept] = rows[r]
        if not fc.fused[j]:
            fc.fused[j] = True
            slot[n_groups] = j
            n_groups += 1
        n_kept += 1
    # Groups in ascending id order, so that sums and records do not depend on report order.
    gid = np.sort(slot[:n_groups])
    for g in range(n_groups):
        slot[gid[g]] = g  # slot is indexed by id from here on: id -> group
    return n_kept, gid


@njit(inline=True)
def fill_reports(prm: FloatArray, sn: Any, rows: IntArray, n_kept: int, rep: Any) -> None:
    """The kept rows as reports: node, track id and reported variance (the node filter's
    position variance, or the measurement's σ, by ``report_variance``)."""
    report_filter = prm[P_REPORT_FILTER] != 0.0
    for r in range(n_kept):
        row = rows[r]
        trk = sn.track[row]
        rep.node[r] = sn.node_of[trk]
        rep.track_id[r] = sn.target_of[trk]
        rep.variance[r] = sn.cov[row, 0] if report_filter else sn.var[row]


@njit(inline=True)
def fuse_reports(
    fc: Any, prm: FloatArray, sn: Any, rows: IntArray, n_kept: int, gid: IntArray
) -> tuple[Any, Any]:
    """Step 7's fusion: each reported id's rows fused (``fusion``) into (states (G, 4),
    factored covariances (G, 3)), groups in the order of ``gid``. For ``closest`` a row's
    rank is the distance from its node to the position it reports."""
    n_groups = gid.shape[0]
    group = np.empty(n_kept, dtype=np.intp)
    r_state = np.empty((n_kept, 4))
    r_cov = np.empty((n_kept, 3))
    rank = np.zeros(n_kept)
    closest = int(prm[P_FUSION]) == CLOSEST
    for r in range(n_kept):
        row = rows[r]
        trk = sn.track[row]
        group[r] = fc.scratch_ids[sn.target_of[trk]]
        for c in range(4):
            r_state[r, c] = sn.state[row, c]
        for c in range(3):
            r_cov[r, c] = sn.cov[row, c]
        if closest:
            k = sn.node_of[trk]
            dx, dy = r_state[r, 0] - fc.nodes[k, 0], r_state[r, 1] - fc.nodes[k, 1]
            rank[r] = math.sqrt(dx * dx + dy * dy)
    f_state = np.empty((n_groups, 4))
    f_cov = np.empty((n_groups, 3))
    fuse_groups(int(prm[P_FUSION]), group, n_groups, r_state, r_cov, f_state, f_cov, rank)
    return f_state, f_cov


@njit(inline=True)
def store_fused(
    fc: Any, gid: IntArray, f_state: Any, f_cov: Any, cpi: int, period: int, rec: Any
) -> int:
    """Step 7's result into the FC: a known track's fused estimate replaces its own (its
    age before the reset is recorded as a peak, step 8); an id the FC lacks starts a track.
    Returns how many started."""
    n_started = 0
    peaks = rec.used[1]
    for g in range(gid.shape[0]):
        j = gid[g]
        for c in range(4):
            fc.state[j, c] = f_state[g, c]
        for c in range(3):
            fc.cov[j, c] = f_cov[g, c]
        fc.cov_cpi[j] = cpi
        if fc.was_active[j]:
            rec.peak_period[peaks] = period
            rec.peak_id[peaks] = j
            rec.peak_age[peaks] = fc.age[j]
            peaks += 1
        else:
            fc.active[j] = True
            n_started += 1
    rec.used[1] = peaks
    return n_started


@njit(inline=True)
def update_table(fc: Any, selected: IntArray, n_known: int, rep: Any, n_kept: int) -> None:
    """Step 5: for each selected node, Ñ over the tracks active before this period's new
    ones (NOT_VISIBLE), then 𝒩 over what it reported (VISIBLE, with the variance)."""
    for c in range(selected.shape[0]):
        k = selected[c]
        for jj in range(n_known):
            fc.visibility[fc.ids[jj], k] = NOT_VISIBLE
            fc.variances[fc.ids[jj], k] = np.nan
    for r in range(n_kept):
        k, j = rep.node[r], rep.track_id[r]
        fc.visibility[j, k] = VISIBLE
        fc.variances[j, k] = rep.variance[r]


@njit(inline=True)
def merge_active(fc: Any, n_known: int, n_started: int, gid: IntArray) -> int:
    """The active list: the known tracks (``fc.ids[:n_known]``) merged with the ones started
    this period, ascending, into ``fc.ids``; returns its length."""
    ids = fc.ids
    n_new = n_known + n_started
    merged = np.empty(n_new, dtype=np.intp)
    a, b, o = 0, 0, 0
    while o < n_new:
        while b < gid.shape[0] and fc.was_active[gid[b]]:
            b += 1
        if b >= gid.shape[0] or (a < n_known and ids[a] < gid[b]):
            merged[o] = ids[a]
            a += 1
        else:
            merged[o] = gid[b]
            b += 1
        o += 1
    ids[:n_new] = merged
    fc.counters[0] = n_new
    return n_new


@njit(inline=True)
def advance_ages(
    fc: Any, prm: FloatArray, n_new: int, elapsed: int, cpi: int, period: int, rec: Any
) -> None:
    """Step 8: a fused track's age is 1; another's grows by 1 (or by the CPIs elapsed, for
    ``age_unit = "cpi"``), its estimate held or predicted forward. Then each active track's
    record row (period, id, age, position)."""
    age_cpi = prm[P_AGE_CPI] != 0.0
    predict = prm[P_PREDICT] != 0.0
    dt, qpp, qpv, qvv = prm[P_DT], prm[P_QPP], prm[P_QPV], prm[P_QVV]
    rows_out = rec.used[0]
    for jj in range(n_new):
        j = fc.ids[jj]
        if fc.fused[j]:
            fc.age[j] = 1.0
        else:
            fc.age[j] += elapsed if age_cpi else 1.0
            if predict:
                for _ in range(elapsed):
                    kalman.predict_row(fc.state, fc.cov, j, dt, qpp, qpv, qvv)
                fc.cov_cpi[j] = cpi
        rec.track_period[rows_out] = period
        rec.track_id[rows_out] = j
        rec.track_age[rows_out] = fc.age[j]
        rec.track_pos[rows_out, 0] = fc.state[j, 0]
        rec.track_pos[rows_out, 1] = fc.state[j, 1]
        rows_out += 1
    rec.used[0] = rows_out


@njit
def apply(
    fc: Any, prm: FloatArray, sn: Any, p: int, period: int, selected: IntArray, rec: Any, rep: Any
) -> None:
    """Steps 3–8 of update period ``period`` (0-based in the run; ``p`` in the block ``sn``),
    and its record.

    ``selected`` is K[t], already checked. ``sn`` (``crnsim.engine.loop.Snapshots``) holds
    the block's snapshots: rows ``sn.offsets[p] … sn.offsets[p + 1] − 1`` are the tracks the
    nodes hold after CPI ``sn.cpis[p]`` (``var``: the variance of each row's last
    measurement); ``node_of`` and ``target_of`` describe each node track. The caller makes
    sure ``rec`` has room (:func:`has_room`) and ``rep`` holds a snapshot's rows. Fills
    ``rep`` with the reports, for the policy's ``observe``.
    The steps run in the order 3, 4, 6, 7, 5, 8 (5's Ñ needs 6's retirements, and its 𝒩
    the reports 7 keeps).
    """
    cpi = sn.cpis[p]
    last_cpi = fc.counters[1]
    elapsed = cpi - last_cpi if last_cpi >= 0 else 1
    fc.counters[1] = cpi
    lower_flags(fc, selected, cpi, rec.selected[period])
    rows = np.empty(sn.offsets[p + 1] - sn.offsets[p], dtype=np.intp)
    n_rows = report_rows(fc, sn, p, rows)
    n_known, n_retired = retire(fc, selected)
    clear_reported(fc, sn, rows, n_rows)
    n_kept, gid = group_reports(fc, sn, rows, n_rows)
    fill_reports(prm, sn, rows, n_kept, rep)
    f_state, f_cov = fuse_reports(fc, prm, sn, rows, n_kept, gid)
    n_started = store_fused(fc, gid, f_state, f_cov, cpi, period, rec)
    update_table(fc, selected, n_known, rep, n_kept)
    n_new = merge_active(fc, n_known, n_started, gid)
    advance_ages(fc, prm, n_new, elapsed, cpi, period, rec)
    for g in range(gid.shape[0]):
        fc.fused[gid[g]] = False
    for jj in range(n_new):
        fc.was_active[fc.ids[jj]] = False
    counts = rec.counts[period]
    counts[0], counts[1], counts[2] = n_kept, n_started, n_retired
    counts[3], counts[4] = n_rows - n_kept, selected.shape[0]
    rep.n[0] = n_kept
    rep.n[1] = n_new


@njit
def has_room(fc: Any, sn: Any, p: int, rec: Any) -> bool:
    """Whether ``rec`` can take period ``p`` of ``sn``: its rows are at most the active
    tracks plus the reports."""
    need = fc.counters[0] + sn.offsets[p + 1] - sn.offsets[p]
    return (
        rec.used[0] + need <= rec.track_id.shape[0] and rec.used[1] + need <= rec.peak_id.shape[0]
    )


def new_record(n_periods: int, n_selected: int, n_nodes: int, capacity: int) -> Any:
    """An empty :data:`Record` with room for ``capacity`` track and peak rows."""
    cap = max(capacity, 16)
    return Record(
        np.full((n_periods, n_selected), -1, dtype=np.intp),
        np.zeros((n_periods, n_nodes), dtype=np.bool_),
        np.zeros((n_periods, 5), dtype=np.intp),
        np.zeros(cap, dtype=np.intp),
        np.zeros(cap, dtype=np.intp),
        np.zeros(cap),
        np.zeros((cap, 2)),
        np.zeros(cap, dtype=np.intp),
        np.zeros(cap, dtype=np.intp),
        np.zeros(cap),
        np.zeros(2, dtype=np.intp),
    )


def grow_record(rec: Any, need: int) -> Any:
    """``rec`` with room for at least ``need`` more track and peak rows (doubling)."""
    used_t, used_p = int(rec.used[0]), int(rec.used[1])
    cap = rec.track_id.shape[0]
    if used_t + need <= cap and used_p + need <= rec.peak_id.shape[0]:
        return rec
    new = max(2 * cap, used_t + need, used_p + need)

    def grown(a: np.ndarray, used: int) -> np.ndarray:
        out = np.zeros((new, *a.shape[1:]), dtype=a.dtype)
        out[:used] = a[:used]
        return out

    return rec._replace(
        track_period=grown(rec.track_period, used_t),
        track_id=grown(rec.track_id, used_t),
        track_age=grown(rec.track_age, used_t),
        track_pos=grown(rec.track_pos, used_t),
        peak_period=grown(rec.peak_period, used_p),
        peak_id=grown(rec.peak_id, used_p),
        peak_age=grown(rec.peak_age, used_p),
    )
