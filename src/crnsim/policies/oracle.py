"""``oracle``: a reference that sees the truth (EXTENSIONS.md §3). Not a feasible policy.

It knows each FC track's true current error e_j and which live targets each node truly holds,
and selects greedily to maximise the sum, over the live targets held by at least one selected
node, of e_j; a target the FC has no track of counts e_j = L/2. It shows how much room the
feasible policies leave. Results and reports mark it "uses ground truth".

It needs the truth, which no :class:`~crnsim.policies.View` carries, so it runs only in the
compiled engine (``crnsim.simulate(..., "oracle")``); its ``select`` refuses a View.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.policies.base import BasePolicy, BoolArray, IntArray
from crnsim.policies.solvers import _fill

if TYPE_CHECKING:
    from crnsim.policies.base import View


@njit
def select_into(
    fc: Any,
    cpi: int,
    sn: Any,
    p: int,
    truth: Any,
    miss: float,
    available: BoolArray,
    alpha: float,
    out: IntArray,
) -> None:  # pragma: no cover - compiled
    """The greedy truth-aware choice into ``out``. The node tracks held now are period
    ``p``'s snapshot rows of ``sn`` (``crnsim.engine.loop.Snapshots``); ``truth`` is the
    ground truth's :class:`~crnsim.targets.Truth`."""
    lo, hi = sn.offsets[p], sn.offsets[p + 1]
    snap_track, node_of, target_of = sn.track, sn.node_of, sn.target_of
    first, last, rows_start, position = truth.first, truth.last, truth.rows_start, truth.position
    m = available.shape[0]
    n = out.shape[0]
    nw = np.empty(m)
    for k in range(m):
        nw[k] = 1.0 if available[k] else alpha
    weight = np.zeros(hi - lo)  # e_j of each held row's target, 0 if the target is dead
    for r in range(lo, hi):
        j = target_of[snap_track[r]]
        if first[j] <= cpi <= last[j]:
            if fc.active[j]:
                row = rows_start[j] + cpi - first[j]
                dx = fc.state[j, 0] - position[row, 0]
                dy = fc.state[j, 1] - position[row, 1]
                weight[r - lo] = math.sqrt(dx * dx + dy * dy)
            else:
                weight[r - lo] = miss
    covered = np.zeros(fc.active.shape[0], dtype=np.bool_)
    taken = np.zeros(m, dtype=np.bool_)
    gain = np.zeros(m)
    c = 0
    while c < n:
        gain[:] = 0.0
        for r in range(lo, hi):
            if weight[r - lo] > 0.0 and not covered[target_of[snap_track[r]]]:
                gain[node_of[snap_track[r]]] += weight[r - lo]
        best = -1
        for k in range(m):
            if not taken[k] and (
                best < 0 or gain[k] > gain[best] or (gain[k] == gain[best] and nw[k] > nw[best])
            ):
                best = k
        if gain[best] <= 0.0:
            break
        out[c] = best
        taken[best] = True
        c += 1
        for r in range(lo, hi):
            if node_of[snap_track[r]] == best:
                covered[target_of[snap_track[r]]] = True
    _fill(out, c, n, nw)


class Oracle(BasePolicy):
    """The ground-truth reference (see the module doc); no hyperparameters."""

    #: Marks results and reports: this policy is not feasible.
    uses_ground_truth = True

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """Refused: the oracle needs the truth, which a View does not carry."""
        raise ConfigError(
            "policy 'oracle' uses ground truth and runs only in crnsim's engine "
            "(crnsim.simulate, run_grid, sweep, compare), not from a View"
        )
