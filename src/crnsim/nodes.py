"""The radar nodes: one constant-velocity Kalman filter per (node, target) track, stacked.

Nothing a node does depends on the fusion center except its flag, which the FC lowers when it
selects the node (that part lives in :mod:`crnsim.fusion_center`). So the node stage of a
whole run is computed once, before the FC runs, and the same history can serve every policy
and every capacity (common random numbers).

Because assignment is perfect and a node sees a target for its whole life, every track's
life is known in advance: it starts at the target's first live CPI, is measured in every CPI
the target is live, then coasts until the timeout τ retires it. All measurements are drawn at
once, in time-major order; the loop over CPIs is only the filter arithmetic on stacked rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim import _kernels, kalman
from crnsim.errors import ConfigError
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class NodeHistory:
    """What the nodes did in one run: events per CPI, and their tracks at each update period.

    Tracks are numbered ``0 … P − 1`` in order of initiation (then target, then node).

    Attributes
    ----------
    node, target : (P,) int
        Node holding each track, and the id of the tracked target.
    variance : (P,) float
        σ_kj of each track's (node, target) pair.
    started, last_measured, retired : (P,) int
        CPI of initiation, of the last measurement, and of retirement by the timeout τ
        (``n_cpi`` if still held at the end). A track is held in CPIs ``started … retired − 1``.
    interesting : (n_cpi, M) bool
        Whether node k's CPI n was interesting: an innovation ≥ d_I, or a track initiated or
        retired.
    update_cpis : (U,) int
        CPIs after which an update period happens.
    snapshot_offsets : (U + 1,) int
        Rows ``snapshot_offsets[i] … snapshot_offsets[i + 1] − 1`` of the ``snap_*`` arrays
        are the tracks held at the end of CPI ``update_cpis[i]``.
    snap_track : (S,) int
        Track number of each snapshot row, ascending within an update period.
    snap_pos, snap_vel : (S, 2) float
        Filtered position and velocity.
    snap_cov : (S, 3) float
        Factored covariance (p_pp, p_pv, p_vv); the full one is ``B ⊗ I₂`` (see kalman.py).
    trace : dict of DataFrame or None
        Per-CPI ``measurements`` and ``node_tracks``, when asked for.
    """

    node: IntArray
    target: IntArray
    variance: FloatArray
    started: IntArray
    last_measured: IntArray
    retired: IntArray
    interesting: BoolArray
    update_cpis: IntArray
    snapshot_offsets: IntArray
    snap_track: IntArray
    snap_pos: FloatArray
    snap_vel: FloatArray
    snap_cov: FloatArray
    trace: dict[str, pd.DataFrame] | None = None

    def snapshot(self, i: int) -> slice:
        """Rows of the snapshot of update period ``i`` (0-based)."""
        return slice(int(self.snapshot_offsets[i]), int(self.snapshot_offsets[i + 1]))


def _timeouts(sc: Scenario, last_measured: IntArray, is_update: BoolArray) -> IntArray:
    """CPI in which each track is retired by the timeout τ (``n_cpi`` if never)."""
    n_cpi = sc.n_cpi
    tau = sc.track_timeout
    if sc.timeout_unit == "cpi":
        # Missed CPIs l+1 … l+τ: retired in CPI l + τ.
        retired = last_measured + tau
    else:
        # The update period right after the last measurement saw it; retired in the first
        # CPI that follows τ more update periods.
        before = np.concatenate(([0], np.cumsum(is_update)))  # updates before CPI n
        need = before[np.minimum(last_measured + 1, n_cpi)] + tau
        retired = np.searchsorted(before, need, side="left")
    return np.minimum(retired, n_cpi).astype(np.intp)


def simulate_nodes(
    scenario: Scenario,
    truth: TargetHistory,
    is_update: BoolArray,
    rng: np.random.Generator,
    *,
    trace: bool = False,
    engine: str = "auto",
) -> NodeHistory:
    """Run every node for the whole run.

    Parameters
    ----------
    scenario
        The configuration.
    truth
        The ground truth.
    is_update : (n_cpi,) bool
        Whether an update period follows each CPI.
    rng
        The measurement-noise stream.
    trace
        Also keep per-CPI tables of measurements and node tracks.
    engine
        ``"numpy"`` (the reference), ``"numba"`` (the compiled kernel, extra
        ``crnsim[fast]``) or ``"auto"`` (numba if installed). Both give bit-identical
        results; a trace always uses the numpy path.
    """
    sc = scenario
    n_cpi, m, dt = sc.n_cpi, sc.n_nodes, sc.dt

    # --- the tracks, in order of initiation ------------------------------------------------
    seen = truth.visible & (truth.n_rows > 0)[:, None]
    tgt, node = np.nonzero(seen)
    order = np.lexsort((node, tgt, truth.first[tgt]))
    tgt, node = tgt[order].astype(np.intp), node[order].astype(np.intp)
    n_tracks = tgt.size
    started = truth.first[tgt]
    last_measured = truth.last[tgt]
    retired = _timeouts(sc, last_measured, is_update)
    variance = truth.variance[tgt, node]

    # --- every measurement, time-major: CPI, then track -------------------------------------
    n_meas = last_measured - started + 1
    track_of = np.repeat(np.arange(n_tracks, dtype=np.intp), n_meas)
    offset = (np.cumsum(n_meas) - n_meas).astype(np.intp)
    cpi_of = np.arange(track_of.size, dtype=np.intp) - np.repeat(offset, n_meas)
    cpi_of += started[track_of]
    # Stable, so tracks stay ascending within a CPI; 16-bit keys get numpy's radix sort.
    keys = cpi_of.astype(np.uint16) if n_cpi <= np.iinfo(np.uint16).max else cpi_of
    tm = np.argsort(keys, kind="stable")
    track_of, cpi_of = track_of[tm], cpi_of[tm]
    rows = truth.rows_start[tgt[track_of]] + (cpi_of - started[track_of])
    var_of = variance[track_of]
    # z = truth + noise·√σ; the compiled kernel forms each z itself, in this same order.
    noise = rng.standard_normal((track_of.size, 2))
    sd_of = np.sqrt(var_of)
    meas_start = np.searchsorted(cpi_of, np.arange(n_cpi + 1), side="left")

    # --- initial state of every track: its first measurement, at rest -----------------------
    is_init = cpi_of == started[track_of]
    state = np.zeros((n_tracks, 4))
    state[track_of[is_init], :2] = (
        truth.position[rows[is_init]] + noise[is_init] * sd_of[is_init, None]
    )
    cov = np.column_stack((variance, np.zeros(n_tracks), np.full(n_tracks, sc.speed_max**2)))
    innovation = np.full(track_of.size, np.nan)

    # Tracks begun before CPI n are rows [0, begun[n]); within CPI n's measurements the
    # initiations come last (they are the highest-numbered tracks), so the updates are
    # rows ``meas_start[n] … update_end[n] − 1``.
    first_of = np.searchsorted(started, np.arange(n_cpi + 1), side="left")
    begun = first_of[:-1].astype(np.intp)
    update_end = (meas_start[1:] - np.diff(first_of)).astype(np.intp)

    # --- which tracks each update period's snapshot holds: started ≤ u < retired ------------
    update_cpis = np.flatnonzero(is_update).astype(np.intp)
    lo = np.searchsorted(update_cpis, started, side="left")
    hi = np.searchsorted(update_cpis, retired, side="left")
    n_snap = np.maximum(hi - lo, 0)
    snap_track = np.repeat(np.arange(n_tracks, dtype=np.intp), n_snap)
    snap_period = np.arange(snap_track.size) - np.repeat(np.cumsum(n_snap) - n_snap, n_snap)
    snap_period += np.repeat(lo, n_snap)
    order_keys = snap_period.astype(np.uint16) if update_cpis.size < 2**16 else snap_period
    by_period = np.argsort(order_keys, kind="stable")  # tracks stay ascending within one
    snap_track, snap_period = snap_track[by_period], snap_period[by_period]
    snap_offsets = np.searchsorted(snap_period, np.arange(update_cpis.size + 1)).astype(np.intp)
    snap_state = np.empty((snap_track.size, 4))
    snap_cov = np.empty((snap_track.size, 3))

    loop_args = (
        state, cov, track_of, truth.position, rows, noise, sd_of, var_of, meas_start,
        update_end, begun, is_update,
        snap_offsets, snap_track, retired, dt, *kalman.noise_terms(dt, sc.process_noise),
        innovation, snap_state, snap_cov,
    )  # fmt: skip
    traced: list[pd.DataFrame] = []
    if use_kernel(engine) and not trace:
        _kernels.filter_loop(*loop_args)
        z: FloatArray | None = None
    else:
        z = _filter_loop_numpy(*loop_args, trace=traced if trace else None, node=node, tgt=tgt)

    # --- interesting CPIs: an initiation, a retirement, or a large innovation ---------------
    interesting = np.zeros((n_cpi, m), dtype=bool)
    interesting[started, node] = True
    gone = retired < n_cpi
    interesting[retired[gone], node[gone]] = True
    big = innovation >= sc.flag_threshold  # NaN (initiations) compares False
    interesting[cpi_of[big], node[track_of[big]]] = True

    history_trace = None
    if trace:
        assert z is not None  # a trace always runs the numpy path, which returns z
        history_trace = {
            "measurements": pd.DataFrame(
                {
                    "cpi": cpi_of,
                    "node": node[track_of],
                    "target_id": tgt[track_of],
                    "zx": z[:, 0],
                    "zy": z[:, 1],
                    "variance": var_of,
                }
            ).sort_values(["cpi", "node", "target_id"], kind="stable", ignore_index=True),
            "node_tracks": pd.concat(traced, ignore_index=True).sort_values(
                ["cpi", "node", "target_id"], kind="stable", ignore_index=True
            ),
        }
    return NodeHistory(
        node=node,
        target=tgt,
        variance=variance,
        started=started,
        last_measured=last_measured,
        retired=retired,
        interesting=interesting,
        update_cpis=update_cpis,
        snapshot_offsets=snap_offsets,
        snap_track=snap_track,
        snap_pos=snap_state[:, :2],
        snap_vel=snap_state[:, 2:],
        snap_cov=snap_cov,
        trace=history_trace,
    )


ENGINES = ("auto", "numpy", "numba")


def use_kernel(engine: str) -> bool:
    """Whether ``engine`` selects the compiled kernel; raise ConfigError if unavailable."""
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
    if engine == "numba" and not _kernels.AVAILABLE:
        raise ConfigError("engine 'numba' needs the extra: pip install 'crnsim[fast]'")
    return engine == "numba" or (engine == "auto" and _kernels.AVAILABLE)


def _filter_loop_numpy(
    state: FloatArray,
    cov: FloatArray,
    track_of: IntArray,
    positions: FloatArray,
    rows: IntArray,
    noise: FloatArray,
    sd_of: FloatArray,
    var_of: FloatArray,
    meas_start: IntArray,
    update_end: IntArray,
    begun: IntArray,
    is_update: BoolArray,
    snap_offsets: IntArray,
    snap_track: IntArray,
    retired: IntArray,
    dt: float,
    qpp: float,
    qpv: float,
    qvv: float,
    innovation: FloatArray,
    snap_state: FloatArray,
    snap_cov: FloatArray,
    *,
    trace: list[pd.DataFrame] | None,
    node: IntArray,
    tgt: IntArray,
) -> FloatArray:
    """The node filters of a whole run, CPI by CPI, on stacked rows (the reference path).

    Tracks ``[0, begun[n])`` are predicted in CPI n; measurement rows
    ``meas_start[n] … update_end[n] − 1`` update their tracks; after an update CPI the
    snapshot rows of that period copy the held tracks' states. Writes ``innovation``,
    ``snap_state`` and ``snap_cov`` in place; returns the measurements z (R, 2), truth
    ``positions[rows]`` plus ``noise`` scaled by ``sd_of`` = √σ.
    """
    z = positions[rows] + noise * sd_of[:, None]
    lo_list, hi_list, begun_list = meas_start[:-1].tolist(), update_end.tolist(), begun.tolist()
    n_cpi = len(begun_list)
    i = 0
    for n in range(n_cpi):
        h = begun_list[n]
        if h:
            kalman.predict_terms(state[:h], cov[:h], dt, qpp, qpv, qvv)
        lo, hi = lo_list[n], hi_list[n]
        if hi > lo:
            idx = track_of[lo:hi]
            x, p = state[idx], cov[idx]
            innovation[lo:hi] = kalman.update_stacked(x, p, z[lo:hi], var_of[lo:hi])
            state[idx], cov[idx] = x, p
        if is_update[n]:
            period = slice(int(snap_offsets[i]), int(snap_offsets[i + 1]))
            snap_state[period] = state[snap_track[period]]
            snap_cov[period] = cov[snap_track[period]]
            i += 1
        if trace is not None:
            held = np.flatnonzero(retired[: begun_list[n + 1] if n + 1 < n_cpi else None] > n)
            trace.append(
                _trace_rows(
                    n, held, node, tgt, state, innovation, track_of, lo, int(meas_start[n + 1])
                )
            )
    return z


def _trace_rows(
    n: int,
    held: IntArray,
    node: IntArray,
    tgt: IntArray,
    state: FloatArray,
    innovation: FloatArray,
    track_of: IntArray,
    lo: int,
    hi: int,
) -> pd.DataFrame:
    """The node tracks held after CPI n, with this CPI's innovation (NaN if none)."""
    innov = np.full(held.size, np.nan)
    measured = track_of[lo:hi]
    pos = np.searchsorted(held, measured)
    innov[pos] = innovation[lo:hi]
    return pd.DataFrame(
        {
            "cpi": n,
            "node": node[held],
            "target_id": tgt[held],
            "x": state[held, 0],
            "y": state[held, 1],
            "vx": state[held, 2],
            "vy": state[held, 3],
            "innovation": innov,
        }
    )
