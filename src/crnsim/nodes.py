"""The radar nodes: one constant-velocity Kalman filter per (node, target) track, stacked.

Nothing a node does depends on the fusion center except its flag, which the FC lowers when it
selects the node (that part lives in :mod:`crnsim.fusion_center`). So the node stage of a run
does not depend on the policy or the capacity, and one pass of it can serve every policy and
capacity of a seed (common random numbers).

Because assignment is perfect and a node sees a target for its whole life, every track's life
is known in advance: it starts at the target's first live CPI, is measured in every CPI the
target is live, then coasts until the timeout τ retires it (:class:`NodeTracks`). The filters
then run in *blocks* of consecutive CPIs (:class:`NodeStage`): a block's measurements are
drawn at once, in time-major order (CPI, then track), and one compiled kernel runs the block's
filter arithmetic over the tracks held at that time. Memory is bounded by one block, however
long the run, and the results do not depend on the block size (the noise stream is drawn in
the same order either way; a test checks this).
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim import kalman
from crnsim.engine.jit import njit
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory, Truth

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: Measurement rows a block aims at (about 4 MiB of noise and indices per 2¹⁶ rows).
BLOCK_ROWS = 1 << 17

#: "No event yet" in the per-node event times.
NEVER = -(10**12)


@dataclass(frozen=True, eq=False)
class NodeTracks:
    """Every node track of a run, numbered ``0 … P − 1`` in order of initiation (then target,
    then node).

    Attributes
    ----------
    node, target : (P,) int
        Node holding each track, and the id of the tracked target.
    variance : (P,) float
        σ_kj of each track's (node, target) pair.
    started, last_measured, retired : (P,) int
        CPI of initiation, of the last measurement, and of retirement by the timeout τ
        (``n_cpi`` if still held at the end). A track is held in CPIs ``started … retired − 1``.
    """

    node: IntArray
    target: IntArray
    variance: FloatArray
    started: IntArray
    last_measured: IntArray
    retired: IntArray

    @property
    def size(self) -> int:
        return int(self.node.shape[0])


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


def node_tracks(scenario: Scenario, truth: TargetHistory, is_update: BoolArray) -> NodeTracks:
    """The life of every node track of a run (no filtering yet)."""
    seen = truth.visible & (truth.n_rows > 0)[:, None]
    tgt, node = np.nonzero(seen)
    order = np.lexsort((node, tgt, truth.first[tgt]))
    tgt, node = tgt[order].astype(np.intp), node[order].astype(np.intp)
    last_measured = truth.last[tgt].astype(np.intp)
    return NodeTracks(
        node=node,
        target=tgt,
        variance=truth.variance[tgt, node],
        started=truth.first[tgt].astype(np.intp),
        last_measured=last_measured,
        retired=_timeouts(scenario, last_measured, is_update),
    )


# The compiled kernel's arguments, grouped by what travels together.
_Tracks = namedtuple("_Tracks", "node target variance started last_measured retired")
#: held: the held tracks, ascending, ``held[:counters[0]]``; counters[1]: tracks begun.
_Filters = namedtuple("_Filters", "state cov held counters last_event innov_now")
_Outputs = namedtuple(
    "_Outputs",
    "snap_offsets snap_track snap_state snap_cov last_event interesting "
    "trace_cpi trace_track trace_state trace_innov meas_cpi meas_track z",
)


@njit(inline=True)
def _retire(
    tr: _Tracks, st: _Filters, out: _Outputs, n_held: int, n: int, n0: int, n_cpi: int
) -> int:
    """Drop the held tracks the timeout retires in CPI ``n`` (a track is held in CPIs
    started … retired − 1), marking their nodes' CPI interesting; the number still held."""
    held = st.held
    kept = 0
    for h in range(n_held):
        t = held[h]
        if tr.retired[t] <= n:
            if tr.retired[t] == n and n < n_cpi:
                k = tr.node[t]
                st.last_event[k] = n
                out.interesting[n - n0, k] = True
        else:
            held[kept] = t
            kept += 1
    return kept


@njit(inline=True)
def _start(tr: _Tracks, st: _Filters, n_held: int, n: int) -> int:
    """Append the tracks started in CPI ``n`` (the next numbers, in order of initiation) to
    the held ones; the number now held."""
    while st.counters[1] < tr.started.shape[0] and tr.started[st.counters[1]] == n:
        st.held[n_held] = st.counters[1]
        st.counters[1] += 1
        n_held += 1
    return n_held


@njit(inline=True)
def _measure(
    tr: _Tracks,
    st: _Filters,
    truth: Truth,
    noise: FloatArray,
    out: _Outputs,
    span: IntArray,
    n: int,
    r: int,
    params: FloatArray,
    trace: bool,
) -> int:
    """Measure the held tracks ``span[0] … span[2] − 1`` still measured in CPI ``n``: z =
    truth + noise·√σ, noise rows from ``r`` on, in track order; a new track (from
    ``span[1]`` on) starts at rest at z, an old one is updated and flags an innovation
    ≥ d_I. Returns the next noise row."""
    threshold, vmax2, n0 = params[4], params[5], span[3]
    for h in range(span[0], span[2]):
        t = st.held[h]
        if tr.last_measured[t] < n:
            continue
        j = tr.target[t]
        row = truth.rows_start[j] + (n - truth.first[j])
        sd = math.sqrt(tr.variance[t])
        zx = truth.position[row, 0] + noise[r, 0] * sd
        zy = truth.position[row, 1] + noise[r, 1] * sd
        if trace:
            out.z[r, 0] = zx
            out.z[r, 1] = zy
            out.meas_cpi[r] = n
            out.meas_track[r] = t
        r += 1
        k = tr.node[t]
        if h >= span[1]:  # a new track
            st.state[t, 0] = zx
            st.state[t, 1] = zy
            st.state[t, 2] = 0.0
            st.state[t, 3] = 0.0
            st.cov[t, 0] = tr.variance[t]
            st.cov[t, 1] = 0.0
            st.cov[t, 2] = vmax2
            st.last_event[k] = n
            out.interesting[n - n0, k] = True
        else:
            innovation = kalman.update_row(st.state, st.cov, t, zx, zy, tr.variance[t])
            st.innov_now[t] = innovation
            if innovation >= threshold:
                st.last_event[k] = n
                out.interesting[n - n0, k] = True
    return r


@njit(inline=True)
def _trace_held(st: _Filters, out: _Outputs, n_held: int, n: int, row: int) -> int:
    """Copy the held tracks' states and innovations of CPI ``n`` into the trace from
    ``row`` on; the next trace row."""
    for h in range(n_held):
        t = st.held[h]
        out.trace_cpi[row] = n
        out.trace_track[row] = t
        for c in range(4):
            out.trace_state[row, c] = st.state[t, c]
        out.trace_innov[row] = st.innov_now[t]
        st.innov_now[t] = np.nan
        row += 1
    return row


@njit(inline=True)
def _snapshot(st: _Filters, out: _Outputs, n_held: int, p: int, snap: int) -> int:
    """Update period ``p`` of the block: the held tracks into the snapshot from row
    ``snap`` on, and each node's last interesting CPI; the next snapshot row."""
    out.snap_offsets[p] = snap
    for h in range(n_held):
        t = st.held[h]
        out.snap_track[snap] = t
        for c in range(4):
            out.snap_state[snap, c] = st.state[t, c]
        for c in range(3):
            out.snap_cov[snap, c] = st.cov[t, c]
        snap += 1
    for k in range(st.last_event.shape[0]):
        out.last_event[p, k] = st.last_event[k]
    return snap


@njit
def _node_block(
    tr: _Tracks,
    st: _Filters,
    truth: Truth,
    noise: FloatArray,
    out: _Outputs,
    is_update: BoolArray,
    n0: int,
    n1: int,
    params: FloatArray,
    trace: bool,
) -> None:
    """Run the node filters over CPIs ``n0 … n1 − 1``, in place.

    ``params`` is (dt, q_pp, q_pv, q_vv, d_I, v_max², n_cpi). In each CPI: drop the tracks the
    timeout retires; predict the held ones; update those measured (z = truth + noise·√σ,
    the noise rows taken in order: CPI, then track); start the new ones (tracks
    ``counters[1]`` on) at their first measurement, at rest; mark the interesting CPIs (an
    initiation, a retirement, an innovation ≥ d_I); after an update CPI, copy the held
    tracks into the snapshot and each node's last interesting CPI into ``out.last_event``.
    """
    dt, qpp, qpv, qvv = params[0], params[1], params[2], params[3]
    n_cpi = int(params[6])
    n_held = st.counters[0]
    p = 0
    snap = 0
    trace_row = 0
    r = 0
    span = np.empty(4, dtype=np.intp)  # measured held[span[0]:span[2]], new from span[1]; n0
    for n in range(n0, n1):
        n_held = _retire(tr, st, out, n_held, n, n0, n_cpi)
        for h in range(n_held):
            kalman.predict_row(st.state, st.cov, st.held[h], dt, qpp, qpv, qvv)
        # The measured tracks, ascending: the held ones still measured, then the new ones.
        n_old = n_held
        n_held = _start(tr, st, n_held, n)
        span[0], span[1], span[2], span[3] = 0, n_old, n_held, n0
        r = _measure(tr, st, truth, noise, out, span, n, r, params, trace)
        if trace:
            trace_row = _trace_held(st, out, n_held, n, trace_row)
        if is_update[n]:
            snap = _snapshot(st, out, n_held, p, snap)
            p += 1
    out.snap_offsets[p] = snap
    st.counters[0] = n_held


def _outputs(n_periods: int, n_snap: int, m: int, n_cpis: int, n_trace: int, n_meas: int) -> Any:
    """The kernel's output arrays for a block, zeroed (``_Outputs``)."""
    return _Outputs(
        np.zeros(n_periods + 1, dtype=np.intp),
        np.zeros(n_snap, dtype=np.intp),
        np.zeros((n_snap, 4)),
        np.zeros((n_snap, 3)),
        np.zeros((n_periods, m), dtype=np.intp),
        np.zeros((n_cpis, m), dtype=np.bool_),
        np.zeros(n_trace, dtype=np.intp),
        np.zeros(n_trace, dtype=np.intp),
        np.zeros((n_trace, 4)),
        np.zeros(n_trace),
        np.zeros(n_meas, dtype=np.intp),
        np.zeros(n_meas, dtype=np.intp),
        np.zeros((n_meas, 2)),
    )


def _trace_tables(tr: NodeTracks, out: Any) -> dict[str, pd.DataFrame]:
    """A traced block's ``measurements`` and ``node_tracks`` tables."""
    return {
        "measurements": pd.DataFrame(
            {
                "cpi": out.meas_cpi,
                "node": tr.node[out.meas_track],
                "target_id": tr.target[out.meas_track],
                "zx": out.z[:, 0],
                "zy": out.z[:, 1],
                "variance": tr.variance[out.meas_track],
            }
        ),
        "node_tracks": pd.DataFrame(
            {
                "cpi": out.trace_cpi,
                "node": tr.node[out.trace_track],
                "target_id": tr.target[out.trace_track],
                "x": out.trace_state[:, 0],
                "y": out.trace_state[:, 1],
                "vx": out.trace_state[:, 2],
                "vy": out.trace_state[:, 3],
                "innovation": out.trace_innov,
            }
        ),
    }


@dataclass(frozen=True, eq=False)
class NodeBlock:
    """What the nodes did in CPIs ``first_cpi … end_cpi − 1``.

    Attributes
    ----------
    first_period : int
        0-based index of the block's first update period in the run.
    update_cpis : (U,) int
        CPIs of the block after which an update period happens.
    last_event : (U, M) int
        Per update period, each node's last interesting CPI at or before it (NEVER if none).
    snapshot_offsets : (U + 1,) int
        Rows ``snapshot_offsets[i] … snapshot_offsets[i + 1] − 1`` of ``snap_*`` are the
        tracks held at the end of CPI ``update_cpis[i]``, ascending.
    snap_track : (S,) int
        Track number of each snapshot row.
    snap_state : (S, 4) float
        Filtered state [x, y, vx, vy].
    snap_cov : (S, 3) float
        Factored covariance (p_pp, p_pv, p_vv); the full one is ``B ⊗ I₂`` (kalman.py).
    interesting : (end_cpi − first_cpi, M) bool
        Whether node k's CPI was interesting.
    """

    first_cpi: int
    end_cpi: int
    first_period: int
    update_cpis: IntArray
    last_event: IntArray
    snapshot_offsets: IntArray
    snap_track: IntArray
    snap_state: FloatArray
    snap_cov: FloatArray
    interesting: BoolArray
    trace: dict[str, pd.DataFrame] | None = None


class NodeStage:
    """The node filters of one run, computed block by block.

    Parameters
    ----------
    scenario, truth
        The configuration and the ground truth.
    is_update : (n_cpi,) bool
        Whether an update period follows each CPI.
    rng
        The measurement-noise stream.
    block_cpis
        CPIs per block; default: about :data:`BLOCK_ROWS` measurements per block.
    trace
        Also keep per-CPI tables of measurements and node tracks, per block.
    """

    def __init__(
        self,
        scenario: Scenario,
        truth: TargetHistory,
        is_update: BoolArray,
        rng: np.random.Generator,
        *,
        block_cpis: int | None = None,
        trace: bool = False,
    ) -> None:
        sc = scenario
        self.scenario, self.truth, self.rng, self.trace = sc, truth, rng, trace
        self.is_update = np.ascontiguousarray(is_update, dtype=np.bool_)
        self.tracks = tr = node_tracks(sc, truth, self.is_update)
        if block_cpis is None:
            per_cpi = max(sc.mean_targets * sc.n_nodes * sc.components.sensing.share, 1.0)
            block_cpis = int(np.clip(BLOCK_ROWS / per_cpi, 8, 4096))
        self.block_cpis = max(int(block_cpis), 1)
        self.update_cpis = np.flatnonzero(self.is_update).astype(np.intp)
        self._tracks = _Tracks(
            tr.node, tr.target, tr.variance, tr.started, tr.last_measured, tr.retired
        )
        self._truth = truth.arrays
        p = tr.size
        self._filters = _Filters(
            np.zeros((p, 4)),
            np.zeros((p, 3)),
            np.zeros(p, dtype=np.intp),
            np.zeros(2, dtype=np.intp),
            np.full(sc.n_nodes, NEVER, dtype=np.intp),
            np.full(p, np.nan),
        )
        self._params = np.array(
            [
                sc.dt,
                *kalman.noise_terms(sc.dt, sc.process_noise),
                sc.flag_threshold,
                sc.speed_max**2,
                sc.n_cpi,
            ],
            dtype=np.float64,
        )
        self._retired_sorted = np.sort(tr.retired)
        self._begun = 0  # tracks started before the next block
        self._pending = np.zeros(0, dtype=np.intp)  # started tracks still to be measured

    def __iter__(self) -> Iterator[NodeBlock]:
        n_cpi = self.scenario.n_cpi
        for n0 in range(0, n_cpi, self.block_cpis):
            yield self._block(n0, min(n0 + self.block_cpis, n_cpi))

    def _block(self, n0: int, n1: int) -> NodeBlock:
        tr, sc = self.tracks, self.scenario
        m = sc.n_nodes
        # Measurements in this block: tracks started before n1, last measured at n0 or later.
        begun = int(np.searchsorted(tr.started, n1, side="left"))
        cand = np.concatenate((self._pending, np.arange(self._begun, begun, dtype=np.intp)))
        cand = cand[tr.last_measured[cand] >= n0]
        self._begun = begun
        self._pending = cand[tr.last_measured[cand] >= n1]
        n_meas = int(
            (
                np.minimum(tr.last_measured[cand], n1 - 1) - np.maximum(tr.started[cand], n0) + 1
            ).sum()
        )
        # Drawn at once, in the order the kernel takes them (CPI, then track): the stream
        # does not depend on the block size.
        noise = self.rng.standard_normal((n_meas, 2))

        # Snapshot sizes: tracks held at the end of each update CPI u, started ≤ u < retired.
        first_period = int(np.searchsorted(self.update_cpis, n0))
        ucpis = self.update_cpis[first_period : np.searchsorted(self.update_cpis, n1)]
        n_held = np.searchsorted(tr.started, ucpis, side="right") - np.searchsorted(
            self._retired_sorted, ucpis, side="right"
        )
        n_snap = int(n_held.sum())
        n_trace = 0
        if self.trace:
            cpis = np.arange(n0, n1)
            n_trace = int(
                (
                    np.searchsorted(tr.started, cpis, side="right")
                    - np.searchsorted(self._retired_sorted, cpis, side="right")
                ).sum()
            )
        out = _outputs(ucpis.size, n_snap, m, n1 - n0, n_trace, n_meas if self.trace else 0)
        _node_block(
            self._tracks,
            self._filters,
            self._truth,
            noise,
            out,
            self.is_update,
            n0,
            n1,
            self._params,
            self.trace,
        )
        trace = _trace_tables(tr, out) if self.trace else None
        return NodeBlock(
            first_cpi=n0,
            end_cpi=n1,
            first_period=first_period,
            update_cpis=ucpis,
            last_event=out.last_event,
            snapshot_offsets=out.snap_offsets,
            snap_track=out.snap_track,
            snap_state=out.snap_state,
            snap_cov=out.snap_cov,
            interesting=out.interesting,
            trace=trace,
        )


def __getattr__(name: str) -> Any:
    """The names that moved to :mod:`crnsim.node_history`, still importable from here for
    one release, with a DeprecationWarning."""
    if name in ("NodeHistory", "join_blocks", "simulate_nodes"):
        import warnings

        from crnsim import node_history

        warnings.warn(
            f"crnsim.nodes.{name} moved to crnsim.node_history.{name}; the old name goes in "
            "crnsim 0.3",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(node_history, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
