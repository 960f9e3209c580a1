"""Literal, per-object reference implementations of the model, for testing the engine.

Written straight from MODEL.md and the paper's Algorithms 1 and 2, with Python loops and
dicts and the textbook 4×4 Kalman filter: slow and obvious, so that the vectorized engine can
be checked against them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crnsim import kalman
from crnsim.node_history import NodeHistory
from crnsim.policies.base import NOT_VISIBLE, UNKNOWN, VISIBLE, Reports, make_view
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory


def textbook_filter(
    zs: np.ndarray, variance: float, n_coast: int, sc: Scenario
) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """Run the 4×4 CV Kalman filter on measurements ``zs`` then coast ``n_coast`` CPIs.

    Returns the state and covariance after every CPI and the innovations (NaN at start).
    """
    f = kalman.transition(sc.dt)
    q = kalman.process_covariance(sc.dt, sc.process_noise)
    h = np.hstack((np.eye(2), np.zeros((2, 2))))
    r = variance * np.eye(2)
    x = np.array([zs[0][0], zs[0][1], 0.0, 0.0])
    p = np.diag([variance, variance, sc.speed_max**2, sc.speed_max**2])
    states, covs, innov = [x.copy()], [p.copy()], [np.nan]
    for k in range(1, len(zs) + n_coast):
        x = f @ x
        p = f @ p @ f.T + q
        if k < len(zs):
            y = zs[k] - h @ x
            s = h @ p @ h.T + r
            gain = p @ h.T @ np.linalg.inv(s)
            x = x + gain @ y
            p = (np.eye(4) - gain @ h) @ p
            innov.append(float(np.linalg.norm(y)))
        else:
            innov.append(np.nan)
        states.append(x.copy())
        covs.append(p.copy())
    return states, covs, innov


def flags_literal(
    interesting: np.ndarray, selected_at: dict[int, list[int]], a_max: int
) -> np.ndarray:
    """Algorithm 1's flag, CPI by CPI, with the FC lowering A_k when it selects node k.

    ``selected_at[n]`` lists the nodes selected in the update period after CPI n. Returns the
    flag after each CPI's node processing (before that CPI's update period), (n_cpi, M).
    """
    n_cpi, m = interesting.shape
    flag = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=int)
    out = np.zeros((n_cpi, m), dtype=bool)
    for n in range(n_cpi):
        for k in range(m):
            if interesting[n, k]:
                flag[k] = True
                count[k] = 1
            elif flag[k]:
                count[k] += 1
            if count[k] > a_max:
                flag[k] = False
        out[n] = flag
        for k in selected_at.get(n, []):
            flag[k] = False
    return out


def fusion_center_literal(
    sc: Scenario,
    truth: TargetHistory,
    nodes: NodeHistory,
    policy: Any,
    rng: np.random.Generator,
) -> dict[str, list[Any]]:
    """Algorithm 2 with dicts and loops; returns per-period records, errors and peaks."""
    m = sc.n_nodes
    interesting = nodes.interesting
    flag = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=int)
    active: dict[int, dict[str, Any]] = {}
    table: dict[tuple[int, int], int] = {}
    reported_var: dict[tuple[int, int], float] = {}
    out: dict[str, list[Any]] = {
        "selected": [],
        "n_tracks": [],
        "mean_age": [],
        "errors": [],
        "peaks": [],
    }
    update_cpis = set(nodes.update_cpis.tolist())
    cap = _capacities(sc, rng, len(update_cpis))
    t = 0
    last_cpi = -1
    for n in range(sc.n_cpi):
        for k in range(m):  # Algorithm 1's flag
            if interesting[n, k]:
                flag[k], count[k] = True, 1
            elif flag[k]:
                count[k] += 1
            if count[k] > a_max(sc):
                flag[k] = False
        if n not in update_cpis:
            continue
        t += 1
        elapsed = n - last_cpi if last_cpi >= 0 else 1
        last_cpi = n
        ids = sorted(active)
        view = make_view(
            t=t,
            cpi=n,
            capacity=cap[t - 1],
            available=flag.copy(),
            track_ids=np.array(ids, dtype=np.intp),
            ages=np.array([active[j]["age"] for j in ids], dtype=float),
            visibility=np.array(
                [[table.get((k, j), UNKNOWN) for j in ids] for k in range(m)], dtype=np.int8
            ).reshape(m, len(ids)),
            variances=np.array(
                [[reported_var.get((k, j), np.nan) for j in ids] for k in range(m)]
            ).reshape(m, len(ids)),
            scenario=sc,
            track_variance=np.array([position_variance(active[j], n, sc) for j in ids]),
        )
        selected = [int(k) for k in policy.select(view, rng)]
        for k in selected:
            flag[k] = False
        # Reports: each selected node's held tracks.
        i = int(np.searchsorted(nodes.update_cpis, n))
        rows = range(nodes.snapshot_offsets[i], nodes.snapshot_offsets[i + 1])
        reports: dict[int, list[tuple[int, np.ndarray, np.ndarray, float]]] = {
            k: [] for k in selected
        }
        for row in rows:
            trk = nodes.snap_track[row]
            k = int(nodes.node[trk])
            if k in reports:
                state = np.concatenate((nodes.snap_pos[row], nodes.snap_vel[row]))
                var = (
                    nodes.snap_cov[row, 0]
                    if sc.report_variance == "filter"
                    else nodes.snap_var[row]
                )
                reports[k].append((int(nodes.target[trk]), state, nodes.snap_cov[row], float(var)))
        # Retirement.
        heard = {j for k in selected for j, *_ in reports[k]}
        for k in selected:
            now = {j for j, *_ in reports[k]}
            for j in list(active):
                # lost by k, and reported by no selected node in this period
                if table.get((k, j)) == VISIBLE and j not in now and j not in heard:
                    del active[j]  # a later report of j starts a new track
                    for kk in range(m):
                        table.pop((kk, j), None)
                        reported_var.pop((kk, j), None)
        known = set(active)  # after retirement, before this period's new tracks
        # Fusion.
        by_id: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        nearness: dict[int, list[float]] = {}  # for "closest": node to reported position
        for k in selected:
            for j, state, cov, _ in reports[k]:
                by_id.setdefault(j, []).append((state, cov))
                if truth.nodes is not None:
                    nearness.setdefault(j, []).append(
                        float(np.hypot(*(state[:2] - truth.nodes[k])))
                    )
        peaks = []
        for j, items in by_id.items():
            fused = fuse_literal(sc.fusion, items, nearness.get(j))
            if j in active:
                peaks.append((t, j, active[j]["age"]))
                active[j].update(state=fused[0], cov=fused[1], fresh=True, cov_cpi=n)
            else:
                active[j] = {"state": fused[0], "cov": fused[1], "age": 1.0, "fresh": True,
                             "cov_cpi": n}  # fmt: skip
        # Table.
        for k in selected:
            for j in known:
                table[(k, j)] = NOT_VISIBLE
                reported_var.pop((k, j), None)
            for j, _, _, var in reports[k]:
                if j in active:
                    table[(k, j)] = VISIBLE
                    reported_var[(k, j)] = var
        # Ages.
        for j in active:
            if active[j].pop("fresh", False):
                active[j]["age"] = 1.0
            else:
                active[j]["age"] += elapsed if sc.age_unit == "cpi" else 1.0
                if sc.between_updates == "predict":  # the textbook 4×4 prediction
                    f = kalman.transition(sc.dt)
                    q = kalman.process_covariance(sc.dt, sc.process_noise)
                    x, p = active[j]["state"], kalman.covariance_matrix(active[j]["cov"][None])[0]
                    for _ in range(elapsed):
                        x, p = f @ x, f @ p @ f.T + q
                    active[j]["state"], active[j]["cov"] = x, np.array([p[0, 0], p[0, 2], p[2, 2]])
                    active[j]["cov_cpi"] = n
        if hasattr(policy, "observe"):
            rows_r = [(k, j, v) for k in selected for j, _, _, v in reports[k]]
            policy.observe(
                Reports(
                    t=t,
                    selected=np.array(selected, dtype=np.intp),
                    node=np.array([r[0] for r in rows_r], dtype=np.intp),
                    track_id=np.array([r[1] for r in rows_r], dtype=np.intp),
                    variance=np.array([r[2] for r in rows_r], dtype=float),
                    n_tracks=len(active),
                )
            )
        out["selected"].append(selected)
        out["n_tracks"].append(len(active))
        out["mean_age"].append(np.mean([a["age"] for a in active.values()]) if active else np.nan)
        for j in sorted(active):
            if truth.first[j] <= n <= truth.last[j]:
                row = truth.rows_start[j] + n - truth.first[j]
                err = float(np.linalg.norm(active[j]["state"][:2] - truth.position[row]))
                out["errors"].append((t, j, err, active[j]["age"]))
        out["peaks"].extend(sorted(peaks, key=lambda p: p[1]))
    return out


def position_variance(track: dict[str, Any], n: int, sc: Scenario) -> float:
    """s_j: the FC's per-axis position variance of a track, predicted (4×4, textbook) to CPI n."""
    f = kalman.transition(sc.dt)
    q = kalman.process_covariance(sc.dt, sc.process_noise)
    p = kalman.covariance_matrix(track["cov"][None])[0]
    for _ in range(n - track["cov_cpi"]):
        p = f @ p @ f.T + q
    return float(p[0, 0])


def a_max(sc: Scenario) -> int:
    return sc.flag_hold


def _capacities(sc: Scenario, rng: np.random.Generator, n_periods: int) -> list[int]:
    """C_t of each period: min(C, M), or for a ``rate`` capacity ⌊x⌋ + [u_t < frac(x)],
    x = M δ Δt, u_t the uniforms of the capacity's stream (the child (1 << 40) + 5 of the
    policy stream's seed), capped at M."""
    comp = sc.components.capacity
    if comp.kind != "rate":
        return [sc.n_selected] * n_periods
    seq = rng.bit_generator.seed_seq
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, (1 << 40) + 5))
    u = np.random.default_rng(child).random(n_periods)
    x = sc.n_nodes * comp.rate * sc.dt
    return [
        min(sc.n_nodes, int(np.floor(x)) + int(u[i] < x - np.floor(x))) for i in range(n_periods)
    ]


def fuse_literal(
    rule: str, items: list[tuple[np.ndarray, np.ndarray]], rank: list[float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Fuse (state (4,), factored cov (3,)) items with full 4×4 matrices; ``closest`` takes
    the item of the smallest ``rank`` (the first, if none is given)."""
    if rule == "closest":
        return items[0 if rank is None else int(np.argmin(rank))]
    states = [s for s, _ in items]
    covs = [kalman.covariance_matrix(c[None])[0] for _, c in items]
    if rule == "mean":
        return np.mean(states, axis=0), np.mean([c for _, c in items], axis=0)
    if rule == "information":
        weights = [1.0] * len(items)
    else:  # covariance intersection, ω ∝ 1 / tr P
        inv_tr = [1.0 / np.trace(c) for c in covs]
        weights = [w / sum(inv_tr) for w in inv_tr]
    info = sum(w * np.linalg.inv(c) for w, c in zip(weights, covs, strict=True))
    p = np.linalg.inv(info)
    x = p @ sum(w * np.linalg.inv(c) @ s for w, c, s in zip(weights, covs, states, strict=True))
    return x, np.array([p[0, 0], p[0, 2], p[2, 2]])
