"""Compiled kernels (numba, the optional extra ``crnsim[fast]``).

Each kernel performs exactly the floating-point operations of its numpy reference, in the
same order and without fused multiply-adds (no fastmath), so the two paths give
bit-identical results; the tests check this. Import :data:`AVAILABLE` to know whether numba
is installed.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import numpy as np

AVAILABLE = importlib.util.find_spec("numba") is not None


def _filter_loop(
    state: Any,
    cov: Any,
    track_of: Any,
    positions: Any,
    rows: Any,
    noise: Any,
    sd_of: Any,
    var_of: Any,
    meas_start: Any,
    update_end: Any,
    begun: Any,
    is_update: Any,
    snap_offsets: Any,
    snap_track: Any,
    retired: Any,
    dt: float,
    qpp: float,
    qpv: float,
    qvv: float,
    innovation: Any,
    snap_state: Any,
    snap_cov: Any,
) -> None:  # pragma: no cover - compiled
    """The node filters of a whole run; see ``crnsim.nodes._filter_loop_numpy``.

    Unlike the numpy path it skips retired tracks, whose rows nobody reads again.
    """
    two_dt = 2.0 * dt
    dt2 = dt * dt
    i = 0
    for n in range(begun.shape[0]):
        for t in range(begun[n]):
            if retired[t] <= n:
                continue
            state[t, 0] += dt * state[t, 2]
            state[t, 1] += dt * state[t, 3]
            pp = cov[t, 0]
            pv = cov[t, 1]
            vv = cov[t, 2]
            cov[t, 0] = pp + two_dt * pv + dt2 * vv + qpp
            cov[t, 1] = pv + dt * vv + qpv
            cov[t, 2] = vv + qvv
        for r in range(meas_start[n], update_end[n]):
            t = track_of[r]
            row = rows[r]  # z = truth + noise·√σ, as the numpy path forms it
            rx = (positions[row, 0] + noise[r, 0] * sd_of[r]) - state[t, 0]
            ry = (positions[row, 1] + noise[r, 1] * sd_of[r]) - state[t, 1]
            pp = cov[t, 0]
            pv = cov[t, 1]
            var = var_of[r]
            s = pp + var
            k_pos = pp / s
            k_vel = pv / s
            state[t, 0] += k_pos * rx
            state[t, 1] += k_pos * ry
            state[t, 2] += k_vel * rx
            state[t, 3] += k_vel * ry
            cov[t, 2] -= k_vel * pv
            shrink = var / s
            cov[t, 1] = pv * shrink
            cov[t, 0] = pp * shrink
            innovation[r] = math.sqrt(rx * rx + ry * ry)
        if is_update[n]:
            for row in range(snap_offsets[i], snap_offsets[i + 1]):
                t = snap_track[row]
                for c in range(4):
                    snap_state[row, c] = state[t, c]
                for c in range(3):
                    snap_cov[row, c] = cov[t, c]
            i += 1


def _compiled(name: str, fn: Any) -> Any:
    """``fn`` compiled by numba on first use (numba is imported only then), cached on disk."""
    compiled = _CACHE.get(name)
    if compiled is None:
        import numba

        compiled = _CACHE[name] = numba.njit(cache=True, nogil=True)(fn)
    return compiled


_CACHE: dict[str, Any] = {}


def filter_loop(*args: Any) -> None:
    """The compiled :func:`_filter_loop`."""
    _compiled("filter_loop", _filter_loop)(*args)


# --- the fusion center ------------------------------------------------------------------
#: Policies the compiled fusion center runs (others use the Python fusion center).
POLICY_AOI_GREEDY, POLICY_ROUND_ROBIN, POLICY_FULL, POLICY_UCB, POLICY_SCRIPTED = 0, 1, 2, 3, 4
#: Fusion rules, as codes.
FUSE_MEAN, FUSE_INFORMATION, FUSE_INTERSECTION = 0, 1, 2
_VISIBLE, _UNKNOWN, _NOT_VISIBLE = 1, 0, -1


def _fusion_center_loop(
    update_cpis: Any,
    last_event: Any,
    snapshot_offsets: Any,
    snap_track: Any,
    node_of: Any,
    target_of: Any,
    sigma_of: Any,
    snap_pos: Any,
    snap_vel: Any,
    snap_cov: Any,
    n_ids: int,
    n_nodes: int,
    n_sel: int,
    flag_hold: int,
    policy: int,
    age_offset: float,
    alpha: float,
    beta: float,
    gamma: float,
    fusion: int,
    age_in_cpi: bool,
    predict: bool,
    report_filter: bool,
    dt: float,
    qpp: float,
    qpv: float,
    qvv: float,
    out_selected: Any,
    out_available: Any,
    out_counts: Any,
    out_track_id: Any,
    out_track_period: Any,
    out_track_age: Any,
    out_track_pos: Any,
    out_peak_period: Any,
    out_peak_id: Any,
    out_peak_age: Any,
    ucb_c: float,
    ucb_mean_reward: bool,
    ucb_counts: Any,
    ucb_means: Any,
    scripted: Any,
) -> tuple[int, int]:  # pragma: no cover - compiled
    """The whole run of the fusion center; see ``crnsim.fusion_center.FusionCenter.update``.

    Returns the number of track rows and peak rows written. ``ucb_counts`` and
    ``ucb_means`` are UCB's learned state, updated in place; ``scripted`` (U, C) holds the
    selections of a policy that does not look at the view (random selection).
    """
    m = n_nodes
    active = np.zeros(n_ids, dtype=np.bool_)
    closed = np.zeros(n_ids, dtype=np.bool_)
    state = np.zeros((n_ids, 4))
    cov = np.zeros((n_ids, 3))
    age = np.zeros(n_ids)
    visibility = np.zeros((m, n_ids), dtype=np.int8)
    variances = np.full((m, n_ids), np.nan)
    last_selected = np.full(m, -1, dtype=np.int64)
    chosen = np.zeros(m, dtype=np.bool_)
    reported = np.zeros((m, n_ids), dtype=np.bool_)
    fused = np.zeros(n_ids, dtype=np.bool_)
    acc = np.zeros((n_ids, 7))
    count = np.zeros(n_ids)
    inv_trace = np.zeros(n_ids)
    was_active = np.zeros(n_ids, dtype=np.bool_)
    ids = np.empty(n_ids, dtype=np.int64)
    rows = np.empty(snap_track.shape[0], dtype=np.int64)
    rr_next = 0
    last_cpi = -1
    n_track_rows = 0
    n_peak_rows = 0
    two_dt = 2.0 * dt
    dt2 = dt * dt
    for i in range(update_cpis.shape[0]):
        cpi = update_cpis[i]
        elapsed = cpi - last_cpi if last_cpi >= 0 else 1
        last_cpi = cpi
        # 1. Poll.
        for k in range(m):
            last = last_event[i, k]
            out_available[i, k] = (last > last_selected[k]) and (cpi - last < flag_hold)
        n_act = 0
        for j in range(n_ids):
            if active[j]:
                ids[n_act] = j
                n_act += 1
        # 2. Select.
        sel = out_selected[i]
        if policy == POLICY_FULL:
            for c in range(n_sel):
                sel[c] = c
        elif policy == POLICY_SCRIPTED:
            for c in range(n_sel):
                sel[c] = scripted[i, c]
        elif policy == POLICY_UCB:
            # Available first, then index descending, then lowest node (UCB.select).
            index = np.empty(m)
            log_t = math.log(max(i + 1, 1))
            for k in range(m):
                if ucb_counts[k] > 0:
                    index[k] = ucb_means[k] + ucb_c * math.sqrt(2.0 * log_t / ucb_counts[k])
                else:
                    index[k] = np.inf
            taken = np.zeros(m, dtype=np.bool_)
            for c in range(n_sel):
                pick = -1
                for k in range(m):
                    if taken[k]:
                        continue
                    if pick < 0:
                        pick = k
                        continue
                    ua, ub = not out_available[i, k], not out_available[i, pick]
                    if ua < ub or (ua == ub and -index[k] < -index[pick]):
                        pick = k
                taken[pick] = True
                sel[c] = pick
        elif policy == POLICY_ROUND_ROBIN:
            start = rr_next % m
            for c in range(n_sel):
                sel[c] = (start + c) % m
            rr_next = sel[n_sel - 1] + 1
        else:
            nw = np.empty(m)
            for k in range(m):
                nw[k] = 1.0 if out_available[i, k] else alpha
            n_pick = min(n_sel, n_act)
            picked = np.zeros(m, dtype=np.bool_)
            if n_pick > 0:
                left = np.empty((m, n_act))
                for k in range(m):
                    for jj in range(n_act):
                        j = ids[jj]
                        vis = visibility[k, j]
                        if vis == _VISIBLE:
                            a = age[j] + age_offset if age_offset != 0.0 else age[j]
                            f = a / variances[k, j]
                        elif vis == _NOT_VISIBLE:
                            f = gamma
                        else:
                            f = beta
                        left[k, jj] = nw[k] * f
                for c in range(n_pick):
                    best = -np.inf
                    bk, bj = 0, 0
                    for k in range(m):
                        for jj in range(n_act):
                            if left[k, jj] > best:
                                best = left[k, jj]
                                bk, bj = k, jj
                    sel[c] = bk
                    picked[bk] = True
                    for jj in range(n_act):
                        left[bk, jj] = -np.inf
                    for k in range(m):
                        left[k, bj] = -np.inf
            order = np.argsort(-nw, kind="mergesort")
            c = n_pick
            for r in range(m):
                if c >= n_sel:
                    break
                k = order[r]
                if not picked[k]:
                    sel[c] = k
                    c += 1
        for k in range(m):
            chosen[k] = False
        for c in range(n_sel):
            chosen[sel[c]] = True
            last_selected[sel[c]] = cpi
        # 4. Reports of the selected nodes, in snapshot order.
        n_rows = 0
        for row in range(snapshot_offsets[i], snapshot_offsets[i + 1]):
            if chosen[node_of[snap_track[row]]]:
                rows[n_rows] = row
                n_rows += 1
        for r in range(n_rows):
            trk = snap_track[rows[r]]
            reported[node_of[trk], target_of[trk]] = True
        # 6. Retirement (only active tracks can be VISIBLE in the table).
        n_retired = 0
        for jj in range(n_act):
            j = ids[jj]
            drop = False
            for c in range(n_sel):
                k = sel[c]
                if visibility[k, j] == _VISIBLE and not reported[k, j]:
                    drop = True
            if drop:
                active[j] = False
                closed[j] = True
                n_retired += 1
                for k in range(m):
                    visibility[k, j] = _UNKNOWN
                    variances[k, j] = np.nan
        for r in range(n_rows):
            trk = snap_track[rows[r]]
            reported[node_of[trk], target_of[trk]] = False
        n_known = 0
        for jj in range(n_act):  # 5's Ñ: tracks active before this period's new ones
            if active[ids[jj]]:
                ids[n_known] = ids[jj]
                n_known += 1
        for jj in range(n_known):
            was_active[ids[jj]] = True
        # 7. Fusion of open tracks; new ids start tracks. Group sums run in report order,
        # as the numpy rules' np.add.at does.
        n_kept = 0
        for r in range(n_rows):
            j = target_of[snap_track[rows[r]]]
            if closed[j]:
                continue
            rows[n_kept] = rows[r]
            n_kept += 1
            if not fused[j]:
                fused[j] = True
                count[j] = 0.0
                inv_trace[j] = 0.0
                for c in range(7):
                    acc[j, c] = 0.0
            count[j] += 1.0
            if fusion == FUSE_INTERSECTION:
                inv_trace[j] += 1.0 / (snap_cov[rows[r], 0] + snap_cov[rows[r], 2])
        for r in range(n_kept):
            row = rows[r]
            j = target_of[snap_track[row]]
            px, py = snap_pos[row, 0], snap_pos[row, 1]
            vx, vy = snap_vel[row, 0], snap_vel[row, 1]
            a, b, cc = snap_cov[row, 0], snap_cov[row, 1], snap_cov[row, 2]
            if fusion == FUSE_MEAN:
                acc[j, 0] += px
                acc[j, 1] += py
                acc[j, 2] += vx
                acc[j, 3] += vy
                acc[j, 4] += a
                acc[j, 5] += b
                acc[j, 6] += cc
                continue
            # Information weight 1; covariance intersection ω = (1/tr P) / Σ (1/tr P).
            w = 1.0 if fusion == FUSE_INFORMATION else (1.0 / (a + cc)) / inv_trace[j]
            w_det = w / (a * cc - b * b)
            y_pp, y_pv, y_vv = cc * w_det, -b * w_det, a * w_det
            acc[j, 0] += y_pp
            acc[j, 1] += y_pv
            acc[j, 2] += y_vv
            acc[j, 3] += y_pp * px + y_pv * vx
            acc[j, 4] += y_pp * py + y_pv * vy
            acc[j, 5] += y_pv * px + y_vv * vx
            acc[j, 6] += y_pv * py + y_vv * vy
        n_started = 0
        for j in range(n_ids):
            if not fused[j]:
                continue
            if fusion == FUSE_MEAN:
                n = count[j]
                state[j, 0], state[j, 1] = acc[j, 0] / n, acc[j, 1] / n
                state[j, 2], state[j, 3] = acc[j, 2] / n, acc[j, 3] / n
                cov[j, 0], cov[j, 1], cov[j, 2] = acc[j, 4] / n, acc[j, 5] / n, acc[j, 6] / n
            if not active[j]:
                active[j] = True
                n_started += 1
        if fusion != FUSE_MEAN:
            for j in range(n_ids):
                if not fused[j]:
                    continue
                s_pp, s_pv, s_vv = acc[j, 0], acc[j, 1], acc[j, 2]
                det = s_pp * s_vv - s_pv * s_pv
                f_pp, f_pv, f_vv = s_vv / det, -s_pv / det, s_pp / det
                state[j, 0] = f_pp * acc[j, 3] + f_pv * acc[j, 5]
                state[j, 1] = f_pp * acc[j, 4] + f_pv * acc[j, 6]
                state[j, 2] = f_pv * acc[j, 3] + f_vv * acc[j, 5]
                state[j, 3] = f_pv * acc[j, 4] + f_vv * acc[j, 6]
                cov[j, 0], cov[j, 1], cov[j, 2] = f_pp, f_pv, f_vv
        # 5. The table: Ñ over the tracks active before this period's new ones, then 𝒩.
        for c in range(n_sel):
            k = sel[c]
            for jj in range(n_known):
                visibility[k, ids[jj]] = _NOT_VISIBLE
                variances[k, ids[jj]] = np.nan
        for r in range(n_kept):
            row = rows[r]
            trk = snap_track[row]
            k, j = node_of[trk], target_of[trk]
            visibility[k, j] = _VISIBLE
            variances[k, j] = snap_cov[row, 0] if report_filter else sigma_of[trk]
        # 8. Ages (and peaks), then hold or predict.
        for j in range(n_ids):
            if fused[j] and was_active[j]:
                out_peak_period[n_peak_rows] = i
                out_peak_id[n_peak_rows] = j
                out_peak_age[n_peak_rows] = age[j]
                n_peak_rows += 1
        for j in range(n_ids):
            if not active[j]:
                continue
            if fused[j]:
                age[j] = 1.0
            else:
                age[j] += elapsed if age_in_cpi else 1.0
                if predict:
                    for _ in range(elapsed):
                        state[j, 0] += dt * state[j, 2]
                        state[j, 1] += dt * state[j, 3]
                        pp, pv, vv = cov[j, 0], cov[j, 1], cov[j, 2]
                        cov[j, 0] = pp + two_dt * pv + dt2 * vv + qpp
                        cov[j, 1] = pv + dt * vv + qpv
                        cov[j, 2] = vv + qvv
            out_track_period[n_track_rows] = i
            out_track_id[n_track_rows] = j
            out_track_age[n_track_rows] = age[j]
            out_track_pos[n_track_rows, 0] = state[j, 0]
            out_track_pos[n_track_rows, 1] = state[j, 1]
            n_track_rows += 1
        if policy == POLICY_UCB:
            n_active = 0
            for j in range(n_ids):
                if active[j]:
                    n_active += 1
            total = np.zeros(m)
            rows_of = np.zeros(m)
            for r in range(n_kept):
                row = rows[r]
                trk = snap_track[row]
                var = snap_cov[row, 0] if report_filter else sigma_of[trk]
                total[node_of[trk]] += 1.0 / var
                rows_of[node_of[trk]] += 1.0
            for c in range(n_sel):
                k = sel[c]
                if ucb_mean_reward:
                    reward = total[k] / rows_of[k] if rows_of[k] > 0 else 0.0
                else:
                    reward = total[k] / n_active if n_active > 0 else 0.0
                ucb_counts[k] += 1
                ucb_means[k] += (reward - ucb_means[k]) / ucb_counts[k]
        for j in range(n_ids):
            fused[j] = False
        for jj in range(n_known):
            was_active[ids[jj]] = False
        out_counts[i, 0] = n_kept
        out_counts[i, 1] = n_started
        out_counts[i, 2] = n_retired
        out_counts[i, 3] = n_rows - n_kept
    return n_track_rows, n_peak_rows


def fusion_center_loop(*args: Any) -> tuple[int, int]:
    """The compiled :func:`_fusion_center_loop`."""
    result: tuple[int, int] = _compiled("fusion_center_loop", _fusion_center_loop)(*args)
    return result
