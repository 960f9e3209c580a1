"""A whole run of the node stage, its blocks joined: for tests, traces and benchmarks.

The engine itself never holds this (it consumes :class:`~crnsim.nodes.NodeStage`'s blocks
as they come); a traced run, the literal reference and the benchmarks do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from crnsim.nodes import BoolArray, FloatArray, IntArray, NodeBlock, NodeStage, NodeTracks
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory


@dataclass(frozen=True, eq=False)
class NodeHistory:
    """A whole run of the node stage, its blocks joined (for tests, traces and benchmarks).

    The engine itself never holds this: it consumes the blocks as they come. Fields as in
    :class:`NodeTracks` and :class:`NodeBlock`, over the whole run; ``snap_pos`` and
    ``snap_vel`` are the two halves of the snapshot states.
    """

    node: IntArray
    target: IntArray
    variance: FloatArray
    started: IntArray
    last_measured: IntArray
    retired: IntArray
    interesting: BoolArray
    update_cpis: IntArray
    last_event: IntArray
    snapshot_offsets: IntArray
    snap_track: IntArray
    snap_pos: FloatArray
    snap_vel: FloatArray
    snap_cov: FloatArray
    snap_var: FloatArray
    visit_offsets: IntArray
    visit_start: IntArray
    visit_end: IntArray
    trace: dict[str, pd.DataFrame] | None = None

    def snapshot(self, i: int) -> slice:
        """Rows of the snapshot of update period ``i`` (0-based)."""
        return slice(int(self.snapshot_offsets[i]), int(self.snapshot_offsets[i + 1]))


def join_blocks(tracks: NodeTracks, blocks: list[NodeBlock], n_nodes: int) -> NodeHistory:
    """One :class:`NodeHistory` from the blocks of a run, in order."""
    offsets = [np.zeros(1, dtype=np.intp)]
    base = 0
    for b in blocks:
        offsets.append(b.snapshot_offsets[1:] + base)
        base += b.snap_track.size
    state = np.concatenate([b.snap_state for b in blocks]) if blocks else np.zeros((0, 4))
    trace = None
    if blocks and blocks[0].trace is not None:
        trace = {
            name: pd.concat(
                [b.trace[name] for b in blocks if b.trace], ignore_index=True
            ).sort_values(["cpi", "node", "target_id"], kind="stable", ignore_index=True)
            for name in ("measurements", "node_tracks")
        }

    def cat(parts: list[np.ndarray], shape: tuple[int, ...], dtype: type) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros(shape, dtype=dtype)

    return NodeHistory(
        node=tracks.node,
        target=tracks.target,
        variance=tracks.variance,
        started=tracks.started,
        last_measured=tracks.last_measured,
        retired=tracks.retired,
        interesting=cat([b.interesting for b in blocks], (0, n_nodes), np.bool_),
        update_cpis=cat([b.update_cpis for b in blocks], (0,), np.intp),
        last_event=cat([b.last_event for b in blocks], (0, n_nodes), np.intp),
        snapshot_offsets=np.concatenate(offsets),
        snap_track=cat([b.snap_track for b in blocks], (0,), np.intp),
        snap_pos=state[:, :2],
        snap_vel=state[:, 2:],
        snap_cov=cat([b.snap_cov for b in blocks], (0, 3), np.float64),
        snap_var=cat([b.snap_var for b in blocks], (0,), np.float64),
        visit_offsets=tracks.visit_offsets,
        visit_start=tracks.visit_start,
        visit_end=tracks.visit_end,
        trace=trace,
    )


def simulate_nodes(
    scenario: Scenario,
    truth: TargetHistory,
    is_update: BoolArray,
    rng: np.random.Generator,
    *,
    trace: bool = False,
    block_cpis: int | None = None,
) -> NodeHistory:
    """Run every node for the whole run and join the blocks (see :class:`NodeStage`)."""
    stage = NodeStage(scenario, truth, is_update, rng, block_cpis=block_cpis, trace=trace)
    return join_blocks(stage.tracks, list(stage), scenario.n_nodes)
