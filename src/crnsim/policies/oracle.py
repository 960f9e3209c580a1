"""``oracle``: a reference that sees the truth (defined in docs/policies.md). Not a feasible policy.

It knows each FC track's true current error e_j and which live targets each node truly holds,
and selects greedily to maximise the sum, over the live targets held by at least one selected
node, of e_j; a target the FC has no track of counts e_j = L/2. It shows how much room the
feasible policies leave. Results and reports mark it "uses ground truth".

It needs the truth, which no :class:`~crnsim.policies.View` carries, so it runs only in the
compiled engine (``crnsim.simulate(..., "oracle")``): it has compiled kernels and no
``select(view, rng)``.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any

import numpy as np

from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.errors import ConfigError
from crnsim.policies.base import BoolArray, IntArray, KernelPolicy
from crnsim.policies.compiled import Kernels, Setting, no_observe
from crnsim.policies.solvers import _fill
from crnsim.targets import Truth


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
) -> None:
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


#: The compiled state: the ground truth and (L/2 for a missed target, α) (2,).
State = namedtuple("State", "truth constants")


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    select_into(fc, sn.cpis[p], sn, p, st.truth, st.constants[0], available, st.constants[1],
                out)  # fmt: skip
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


class Oracle(KernelPolicy):
    """The ground-truth reference (see the module doc); no hyperparameters.

    It has no ``select(view, rng)``: the truth it needs is in no View. The engine gives it
    the truth (``uses_ground_truth``) and runs its compiled kernels.
    """

    #: Marks results and reports: this policy is not feasible; the engine gives it the truth.
    uses_ground_truth = True

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form, with the run's ground truth."""
        truth, sc = setting.truth, setting.scenario
        if truth is None:
            raise ConfigError("policy 'oracle' needs the truth: run it through crnsim.simulate")
        arrays = Truth(truth.first.astype(np.intp), truth.last.astype(np.intp),
                       truth.rows_start.astype(np.intp), truth.position)  # fmt: skip
        state = State(arrays, np.array([sc.region_size / 2.0, float(sc.alpha)]))
        return Kernels(select_kernel, no_observe, state, sc.n_selected, run=run)
