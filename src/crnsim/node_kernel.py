"""The node stage's compiled CPI steps: one kernel runs a block of CPIs over the held tracks.

:class:`crnsim.nodes.NodeStage` prepares the arrays (the tracks' lives, the filters' state,
the block's noise and outputs) and calls :func:`node_block`; each step of a CPI is a small
inlined function here (retire, predict, start, see, measure, trace, snapshot).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
import numpy.typing as npt

from crnsim import kalman
from crnsim.engine.jit import njit
from crnsim.targets import Truth

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

# The compiled kernel's arguments, grouped by what travels together.
Tracks = namedtuple(
    "Tracks", "node target variance started retired visit_offsets visit_start visit_end"
)
#: held: the held tracks, ascending, ``held[:counters[0]]``; counters[1]: tracks begun;
#: visit: each track's current visit; last_var: the variance of its last measurement;
#: seen: whether each held track (by place in ``held``) is in view this CPI.
Filters = namedtuple("Filters", "state cov held counters last_event innov_now visit last_var seen")
Outputs = namedtuple(
    "Outputs",
    "snap_offsets snap_track snap_state snap_cov snap_var last_event interesting "
    "trace_cpi trace_track trace_state trace_innov meas_cpi meas_track z meas_var",
)
#: The noise of a measurement (params[P_NOISE]): the pair's variance σ_kj, or range noise
#: (params[P_RANGE]·max(d², params[P_RANGE + 1]), d the range from the node).
NOISE_PAIR, NOISE_RANGE = 0, 1
P_NOISE, P_RANGE = 7, 8


@njit(inline=True)
def _retire(tr: Tracks, st: Filters, out: Outputs, n_held: int, n: int, n0: int, n_cpi: int) -> int:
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
def _start(tr: Tracks, st: Filters, n_held: int, n: int) -> int:
    """Append the tracks started in CPI ``n`` (the next numbers, in order of initiation) to
    the held ones; the number now held."""
    while st.counters[1] < tr.started.shape[0] and tr.started[st.counters[1]] == n:
        t = st.counters[1]
        st.held[n_held] = t
        st.visit[t] = tr.visit_offsets[t]
        st.counters[1] += 1
        n_held += 1
    return n_held


@njit(inline=True)
def _see(tr: Tracks, st: Filters, truth: Truth, out: Outputs, n_held: int, n: int, n0: int) -> None:
    """Whether each held track's node sees its target in CPI ``n``, into ``st.seen``. Moves
    a track to its next visit when the current one is over, and raises the node's flag when
    the target leaves its view alive or comes back into it. (One call per CPI over all held
    tracks: numba does not inline a step called once per track.)"""
    for h in range(n_held):
        t = st.held[h]
        c = st.visit[t]
        k = tr.node[t]
        if n > tr.visit_end[c]:
            if n == tr.visit_end[c] + 1 and n <= truth.last[tr.target[t]]:  # left, live
                st.last_event[k] = n
                out.interesting[n - n0, k] = True
            if c + 1 < tr.visit_offsets[t + 1]:
                c += 1
                st.visit[t] = c
        inside = tr.visit_start[c] <= n <= tr.visit_end[c]
        st.seen[h] = inside
        if inside and n == tr.visit_start[c] and c > tr.visit_offsets[t]:  # back in view
            st.last_event[k] = n
            out.interesting[n - n0, k] = True


@njit(inline=True)
def _measure(
    tr: Tracks,
    st: Filters,
    truth: Truth,
    noise: FloatArray,
    out: Outputs,
    span: IntArray,
    n: int,
    r: int,
    params: FloatArray,
    nodes: FloatArray,
    trace: bool,
) -> int:
    """Measure the held tracks ``span[0] … span[2] − 1`` whose node sees the target in CPI
    ``n``: z = truth + noise·√σ (σ the pair's, or from the range by ``params[P_NOISE]``),
    noise rows from ``r`` on, in track order; a new track (from ``span[1]`` on) starts at
    rest at z, an old one is updated and flags an innovation ≥ d_I. Returns the next noise
    row."""
    threshold, vmax2, n0 = params[4], params[5], span[3]
    by_range = params[P_NOISE] == NOISE_RANGE
    for h in range(span[0], span[2]):
        t = st.held[h]
        if not st.seen[h]:
            continue
        j = tr.target[t]
        k = tr.node[t]
        row = truth.rows_start[j] + (n - truth.first[j])
        px, py = truth.position[row, 0], truth.position[row, 1]
        var = tr.variance[t]
        if by_range:
            dx, dy = px - nodes[k, 0], py - nodes[k, 1]
            var = params[P_RANGE] * max(dx * dx + dy * dy, params[P_RANGE + 1])
        st.last_var[t] = var
        sd = math.sqrt(var)
        zx = px + noise[r, 0] * sd
        zy = py + noise[r, 1] * sd
        if trace:
            out.z[r, 0] = zx
            out.z[r, 1] = zy
            out.meas_cpi[r] = n
            out.meas_track[r] = t
            out.meas_var[r] = var
        r += 1
        if h >= span[1]:  # a new track
            st.state[t, 0] = zx
            st.state[t, 1] = zy
            st.state[t, 2] = 0.0
            st.state[t, 3] = 0.0
            st.cov[t, 0] = var
            st.cov[t, 1] = 0.0
            st.cov[t, 2] = vmax2
            st.last_event[k] = n
            out.interesting[n - n0, k] = True
        else:
            innovation = kalman.update_row(st.state, st.cov, t, zx, zy, var)
            st.innov_now[t] = innovation
            if innovation >= threshold:
                st.last_event[k] = n
                out.interesting[n - n0, k] = True
    return r


@njit(inline=True)
def _trace_held(st: Filters, out: Outputs, n_held: int, n: int, row: int) -> int:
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
def _snapshot(st: Filters, out: Outputs, n_held: int, p: int, snap: int) -> int:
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
        out.snap_var[snap] = st.last_var[t]
        snap += 1
    for k in range(st.last_event.shape[0]):
        out.last_event[p, k] = st.last_event[k]
    return snap


@njit
def node_block(
    tr: Tracks,
    st: Filters,
    truth: Truth,
    noise: FloatArray,
    out: Outputs,
    is_update: BoolArray,
    n0: int,
    n1: int,
    params: FloatArray,
    nodes: FloatArray,
    trace: bool,
) -> None:
    """Run the node filters over CPIs ``n0 … n1 − 1``, in place.

    ``params`` is (dt, q_pp, q_pv, q_vv, d_I, v_max², n_cpi, noise kind, σ₀²/r², d_min²);
    ``nodes`` the (M, 2) node positions (read by range noise only). In each CPI: drop the
    tracks the timeout retires; predict the held ones; update those whose node sees the
    target (z = truth + noise·√σ, the noise rows taken in order: CPI, then track); start
    the new ones (tracks ``counters[1]`` on) at their first measurement, at rest; mark the
    interesting CPIs (an initiation, a retirement, an innovation ≥ d_I, a target leaving a
    node's view alive or coming back into it); after an update CPI, copy the held tracks
    into the snapshot and each node's last interesting CPI into ``out.last_event``.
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
        _see(tr, st, truth, out, n_held, n, n0)
        span[0], span[1], span[2], span[3] = 0, n_old, n_held, n0
        r = _measure(tr, st, truth, noise, out, span, n, r, params, nodes, trace)
        if trace:
            trace_row = _trace_held(st, out, n_held, n, trace_row)
        if is_update[n]:
            snap = _snapshot(st, out, n_held, p, snap)
            p += 1
    out.snap_offsets[p] = snap
    st.counters[0] = n_held


__all__ = ["NOISE_PAIR", "NOISE_RANGE", "Filters", "Outputs", "Tracks", "node_block"]
