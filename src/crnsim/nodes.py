"""The radar nodes: one constant-velocity Kalman filter per (node, target) track, stacked.

Nothing a node does depends on the fusion center except its flag, which the FC lowers when it
selects the node (that part lives in :mod:`crnsim.fusion_center`). So the node stage of a run
does not depend on the policy or the capacity, and one pass of it can serve every policy and
capacity of a seed (common random numbers).

Because assignment is perfect and the CPIs in which each node sees each target are known in
advance (:attr:`crnsim.targets.TargetHistory.coverage`), every track's life is too: it starts
at the first CPI its node sees the target, is measured in every CPI the node sees it, and
coasts otherwise until the timeout τ retires it (:class:`NodeTracks`). The filters then run
in *blocks* of consecutive CPIs (:class:`NodeStage`): a block's measurements are drawn at
once, in time-major order (CPI, then track), and one compiled kernel
(:mod:`crnsim.node_kernel`) runs the block's filter arithmetic over the tracks held then.
Memory is bounded by one block, however long the run, and the results do not depend on the
block size (the noise stream is drawn in the same order either way; a test checks this).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim import kalman
from crnsim.model.noise import RangeNoise
from crnsim.model.sections import reference_range
from crnsim.node_kernel import NOISE_PAIR, NOISE_RANGE, Filters, Outputs, Tracks, node_block
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory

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
        σ_kj of each track's (node, target) pair (NaN for noise set per measurement).
    started, last_measured, retired : (P,) int
        CPI of initiation, of the last measurement, and of retirement by the timeout τ
        (``n_cpi`` if still held at the end). A track is held in CPIs ``started … retired − 1``.
    visit_offsets : (P + 1,) int
        Track t is measured in the visits ``visit_offsets[t] … visit_offsets[t + 1] − 1``.
    visit_start, visit_end : (V,) int
        First and last CPI of each visit (:mod:`crnsim.coverage`), track by track, in time
        order: the CPIs in which the track's node sees its target. A track of the paper's
        sensing has one visit, its target's whole life.
    """

    node: IntArray
    target: IntArray
    variance: FloatArray
    started: IntArray
    last_measured: IntArray
    retired: IntArray
    visit_offsets: IntArray
    visit_start: IntArray
    visit_end: IntArray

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
    """Every node track of a run, from the visits of :attr:`TargetHistory.coverage` (no
    filtering yet).

    A node's track of a target starts at the first CPI it sees it and is measured in every
    CPI it sees it; when the target leaves its view, the track coasts, and the timeout τ
    retires it unless the target comes back into view first (the track then goes on). A
    visit after the retirement starts a new track.
    """
    cov = truth.coverage
    retire = _timeouts(scenario, cov.end, is_update)  # if the visit were the track's last
    # A visit goes on the track of the visit before if the track is still held when it
    # starts. In CPIs, CPI l + τ is the τ-th miss only if the target is not in view then; in
    # update periods, the track is retired in the CPI after the τ-th missed one, in view or
    # not.
    held_until = retire + (1 if scenario.timeout_unit == "cpi" else 0)
    same = (cov.target[1:] == cov.target[:-1]) & (cov.node[1:] == cov.node[:-1])
    begins = np.ones(cov.size, dtype=np.bool_)
    begins[1:] = ~(same & (cov.start[1:] < held_until[:-1]))
    head = np.flatnonzero(begins)  # each track's first visit, in (target, node) order
    tail = np.append(head[1:] - 1, cov.size - 1)[: head.size].astype(np.intp)
    tgt, node = cov.target[head], cov.node[head]
    order = np.lexsort((node, tgt, cov.start[head]))  # initiation, then target, then node
    counts = (tail - head + 1)[order]
    # The visits, track by track in the new order (each track's are contiguous already).
    visits = np.repeat(head[order] - np.cumsum(counts) + counts, counts) + np.arange(
        int(counts.sum()), dtype=np.intp
    )
    tgt, node = tgt[order].astype(np.intp), node[order].astype(np.intp)
    return NodeTracks(
        node=node,
        target=tgt,
        variance=truth.variance[tgt, node],
        started=cov.start[head][order].astype(np.intp),
        last_measured=cov.end[tail][order].astype(np.intp),
        retired=retire[tail][order],
        visit_offsets=np.concatenate(([0], np.cumsum(counts))).astype(np.intp),
        visit_start=cov.start[visits].astype(np.intp),
        visit_end=cov.end[visits].astype(np.intp),
    )


def _noise_params(sc: Scenario) -> tuple[float, float, float]:
    """(noise kind, σ₀²/r², d_min²) for the kernel's ``params``."""
    noise = sc.components.noise
    if isinstance(noise, RangeNoise):
        return (NOISE_RANGE, *noise.terms(reference_range(sc.components)))
    return NOISE_PAIR, 0.0, 0.0


def _outputs(n_periods: int, n_snap: int, m: int, n_cpis: int, n_trace: int, n_meas: int) -> Any:
    """The kernel's output arrays for a block, zeroed (``_Outputs``)."""
    return Outputs(
        np.zeros(n_periods + 1, dtype=np.intp),
        np.zeros(n_snap, dtype=np.intp),
        np.zeros((n_snap, 4)),
        np.zeros((n_snap, 3)),
        np.zeros(n_snap),
        np.zeros((n_periods, m), dtype=np.intp),
        np.zeros((n_cpis, m), dtype=np.bool_),
        np.zeros(n_trace, dtype=np.intp),
        np.zeros(n_trace, dtype=np.intp),
        np.zeros((n_trace, 4)),
        np.zeros(n_trace),
        np.zeros(n_meas, dtype=np.intp),
        np.zeros(n_meas, dtype=np.intp),
        np.zeros((n_meas, 2)),
        np.zeros(n_meas),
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
                "variance": out.meas_var,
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
    snap_var : (S,) float
        The variance of the track's last measurement (σ_kj for the paper's noise).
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
    snap_var: FloatArray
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
        self._tracks = Tracks(
            tr.node,
            tr.target,
            tr.variance,
            tr.started,
            tr.retired,
            tr.visit_offsets,
            tr.visit_start,
            tr.visit_end,
        )
        self._truth = truth.arrays
        p = tr.size
        self._filters = Filters(
            np.zeros((p, 4)),
            np.zeros((p, 3)),
            np.zeros(p, dtype=np.intp),
            np.zeros(2, dtype=np.intp),
            np.full(sc.n_nodes, NEVER, dtype=np.intp),
            np.full(p, np.nan),
            np.zeros(p, dtype=np.intp),
            np.full(p, np.nan),
            np.zeros(p, dtype=np.bool_),
        )
        self._params = np.array(
            [
                sc.dt,
                *kalman.noise_terms(sc.dt, sc.process_noise),
                sc.flag_threshold,
                sc.speed_max**2,
                sc.n_cpi,
                *_noise_params(sc),
            ],
            dtype=np.float64,
        )
        self._nodes = (
            np.zeros((sc.n_nodes, 2)) if truth.nodes is None else np.ascontiguousarray(truth.nodes)
        )
        self._retired_sorted = np.sort(tr.retired)
        # Measurements before CPI n, for n = 0 … n_cpi: a block's count is a difference.
        delta = np.zeros(sc.n_cpi + 1, dtype=np.intp)
        np.add.at(delta, tr.visit_start, 1)
        np.add.at(delta, tr.visit_end + 1, -1)
        self._measured_before = np.concatenate(([0], np.cumsum(np.cumsum(delta[:-1]))))

    def __iter__(self) -> Iterator[NodeBlock]:
        n_cpi = self.scenario.n_cpi
        for n0 in range(0, n_cpi, self.block_cpis):
            yield self._block(n0, min(n0 + self.block_cpis, n_cpi))

    def _block(self, n0: int, n1: int) -> NodeBlock:
        tr, sc = self.tracks, self.scenario
        m = sc.n_nodes
        n_meas = int(self._measured_before[n1] - self._measured_before[n0])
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
        node_block(
            self._tracks,
            self._filters,
            self._truth,
            noise,
            out,
            self.is_update,
            n0,
            n1,
            self._params,
            self._nodes,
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
            snap_var=out.snap_var,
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
