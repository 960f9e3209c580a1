"""When each node can see each target: its *visits*, maximal runs of CPIs in view.

A sensing kind decided at birth (the paper's p_o) gives one visit per pair it makes visible,
the target's whole life. A ``dynamic`` kind (``disk``) is asked, for every live CPI of every
target, which nodes see it (:meth:`~crnsim.model.sensing.Sensing.sees`), and its answers
are run-length encoded into visits, chunk by chunk of whole targets, so that memory is
bounded by a chunk whatever the run's length. The node stage builds its tracks from the
visits (:func:`crnsim.nodes.node_tracks`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.errors import UserCodeError, qualified_name, raise_user_error

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: (row, node) cells a chunk of the coverage pass aims at (about 8 MiB of booleans and
#: three times that of the disk's distances).
CHUNK_CELLS = 1 << 20


@dataclass(frozen=True, eq=False)
class Coverage:
    """Every visit of a run, ordered by (target, node, start).

    Attributes
    ----------
    target, node : (S,) int
        The target seen and the node seeing it.
    start, end : (S,) int
        First and last CPI of the visit (both live CPIs of the target, in view).
    uncovered : (n_cpi,) int
        Per CPI, the live targets that no node can see.
    """

    target: IntArray
    node: IntArray
    start: IntArray
    end: IntArray
    uncovered: IntArray

    @property
    def size(self) -> int:
        return int(self.target.shape[0])


def static_coverage(
    visible: BoolArray, first: IntArray, last: IntArray, uncovered: IntArray
) -> Coverage:
    """One visit per visible pair of a target with a live CPI: its whole life."""
    seen = visible & (last >= first)[:, None]
    tgt, node = np.nonzero(seen)  # row-major: (target, node) order
    tgt, node = tgt.astype(np.intp), node.astype(np.intp)
    return Coverage(tgt, node, first[tgt].astype(np.intp), last[tgt].astype(np.intp), uncovered)


def dynamic_coverage(
    sensing: Any,
    nodes: FloatArray | None,
    n_nodes: int,
    region_size: float,
    first: IntArray,
    n_rows: IntArray,
    position: FloatArray,
    n_cpi: int,
) -> tuple[Coverage, BoolArray]:
    """The visits a dynamic sensing kind gives, and (N, M) whether each pair ever meets.

    ``sensing.sees`` is called on chunks of whole targets' rows; its answer is checked (an
    (R, M) bool array) and a user's error is named (:class:`~crnsim.errors.UserCodeError`).
    """
    m = n_nodes
    n = int(n_rows.shape[0])
    per_chunk = max(CHUNK_CELLS // max(m, 1), 1)
    visits: list[tuple[IntArray, IntArray, IntArray, IntArray]] = []
    uncovered = np.zeros(n_cpi, dtype=np.intp)
    ends = np.cumsum(n_rows)
    j0 = 0
    while j0 < n:
        # Whole targets, at least one, up to about per_chunk rows.
        base = int(ends[j0] - n_rows[j0])
        j1 = min(max(int(np.searchsorted(ends, base + per_chunk, side="right")), j0 + 1), n)
        r1 = int(ends[j1 - 1])
        if r1 > base:
            found, cpi, v = _chunk(
                sensing, nodes, m, region_size, first, n_rows, j0, j1, position[base:r1]
            )
            visits.append(found)
            np.add.at(uncovered, cpi[~v.any(axis=1)], 1)
        j0 = j1
    empty = np.zeros(0, dtype=np.intp)
    tgt, node, start, end = (
        [np.concatenate(col) for col in zip(*visits, strict=True)] if visits else [empty] * 4
    )
    order = np.lexsort((start, node, tgt))
    cov = Coverage(tgt[order], node[order], start[order], end[order], uncovered)
    ever = np.zeros((n, m), dtype=np.bool_)
    ever[cov.target, cov.node] = True
    return cov, ever


def _chunk(
    sensing: Any,
    nodes: FloatArray | None,
    m: int,
    region_size: float,
    first: IntArray,
    n_rows: IntArray,
    j0: int,
    j1: int,
    position: FloatArray,
) -> tuple[tuple[IntArray, IntArray, IntArray, IntArray], IntArray, BoolArray]:
    """Visits of targets ``j0 … j1 − 1``, whose rows are ``position``: ((target, node,
    start, end), each row's CPI, the answer)."""
    rows = position.shape[0]
    v = _asked(sensing, position, nodes, region_size, m)
    tgt = np.repeat(np.arange(j0, j1, dtype=np.intp), n_rows[j0:j1])
    head = np.cumsum(n_rows[j0:j1]) - n_rows[j0:j1]  # first row of each target in the chunk
    offset = np.arange(rows, dtype=np.intp) - np.repeat(head, n_rows[j0:j1])
    cpi = first[tgt] + offset
    is_first = offset == 0
    is_last = offset == n_rows[tgt] - 1
    before = np.zeros_like(v)
    before[1:] = v[:-1]
    before[is_first] = False
    after = np.zeros_like(v)
    after[:-1] = v[1:]
    after[is_last] = False
    sr, sk = np.nonzero(v & ~before)
    er, ek = np.nonzero(v & ~after)
    # Each visit has one start and one end; by (node, row) they pair up in order.
    so, eo = np.lexsort((sr, sk)), np.lexsort((er, ek))
    sr, sk, er = sr[so], sk[so], er[eo]
    found = (tgt[sr], sk.astype(np.intp), cpi[sr].astype(np.intp), cpi[er].astype(np.intp))
    return found, cpi, v


def _asked(
    sensing: Any, position: FloatArray, nodes: FloatArray | None, region_size: float, m: int
) -> BoolArray:
    """``sensing.sees(...)`` on a copy of the rows, checked: an (R, M) bool array."""
    try:
        out = sensing.sees(
            position.copy(), None if nodes is None else nodes.copy(), float(region_size)
        )
    except BaseException as exc:
        raise_user_error(exc, sensing, "sees")
    where = f"{qualified_name(sensing)}.sees"
    arr = np.asarray(out)
    if arr.shape != (position.shape[0], m):
        raise UserCodeError(
            f"{where} returned shape {arr.shape}, expected ({position.shape[0]}, {m})"
        )
    if arr.dtype != np.bool_:
        raise UserCodeError(f"{where} returned dtype {arr.dtype}, expected bool")
    return np.array(arr, dtype=np.bool_)


__all__ = ["Coverage", "dynamic_coverage", "static_coverage"]
