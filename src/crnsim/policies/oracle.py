"""``oracle``: a reference that sees the truth (defined in docs/policies.md). Not a feasible policy.

In each update period it selects the C nodes whose reports, fused as the FC fuses them,
leave the lowest GOSPA right after the period: for a candidate set S it runs the FC's own
steps 3–8 (:func:`crnsim.fusion_center.apply`: retirements, new tracks, the scenario's
fusion rule, ages, held or predicted estimates) on a copy of the FC's state, and scores the
tracks it would then hold against the true positions with :mod:`crnsim.gospa`. It
enumerates every C-subset when there are at most ``exact_max`` of them (the best one-step
choice), else it adds, C times, the node that most lowers that GOSPA (greedy). Ties go to
the lowest index (the lexicographically first subset). It shows how much room the feasible
policies leave; results and reports mark it "uses ground truth".

It needs the truth, which no :class:`~crnsim.policies.View` carries, so it runs only in the
compiled engine (``crnsim.simulate(..., "oracle")``): it has compiled kernels and no
``select(view, rng)``.
"""

from __future__ import annotations

import math
import numbers
from collections import namedtuple
from typing import Any

import numpy as np

from crnsim import fusion_center as fcm
from crnsim.engine.jit import njit
from crnsim.engine.periods import run_periods
from crnsim.errors import ConfigError
from crnsim.gospa import _parts
from crnsim.policies.base import IntArray, KernelPolicy
from crnsim.policies.compiled import Kernels, Setting, no_observe, possible_capacities
from crnsim.targets import Truth

#: The default of ``exact_max``: exhaustive search up to this many C-subsets (15 nodes:
#: C = 2 is 105 of them; C = 5, 3,003, is greedy by default: exact, it cost about 440× a
#: default aoi run, and the standard suite of ``crnsim compare`` runs the oracle in every
#: scenario; ``oracle:exact_max=5000`` searches it exactly).
EXACT_MAX = 1000
#: The largest ``exact_max`` accepted (beyond it a period could take hours).
EXACT_MAX_LIMIT = 10**9


def check_exact_max(value: object) -> None:
    """Raise :class:`ConfigError` naming ``exact_max`` unless it is an int in range."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(
            f"option 'exact_max' of policy 'oracle' (the most C-subsets searched "
            f"exhaustively) must be an integer, got {value!r}"
        )
    if not 0 <= int(value) <= EXACT_MAX_LIMIT:
        raise ConfigError(
            f"option 'exact_max' of policy 'oracle' must be in [0, {EXACT_MAX_LIMIT}], "
            f"got {value!r}"
        )


@njit
def live_positions(truth: Any, cpi: int, x: Any) -> int:
    """The true positions of the targets live in CPI ``cpi`` into ``x[:n]``; returns n."""
    first, last, rows_start, position = truth.first, truth.last, truth.rows_start, truth.position
    n = 0
    for j in range(first.shape[0]):
        if first[j] <= cpi <= last[j]:
            row = rows_start[j] + cpi - first[j]
            x[n, 0] = position[row, 0]
            x[n, 1] = position[row, 1]
            n += 1
    return n


@njit
def _copy_row(work: Any, fc: Any, j: int) -> None:
    work.active[j] = fc.active[j]
    work.closed[j] = fc.closed[j]
    work.age[j] = fc.age[j]
    work.cov_cpi[j] = fc.cov_cpi[j]
    for c in range(4):
        work.state[j, c] = fc.state[j, c]
    for c in range(3):
        work.cov[j, c] = fc.cov[j, c]
    for k in range(fc.visibility.shape[1]):
        work.visibility[j, k] = fc.visibility[j, k]
        work.variances[j, k] = fc.variances[j, k]


@njit
def rows_read(st: Any, fc: Any, sn: Any, p: int) -> int:
    """The ids period ``p``'s steps read or write (the active tracks, then the other ids the
    nodes hold), each once, into ``st.rows``; returns how many."""
    rows, mark = st.rows, st.mark
    n = 0
    for jj in range(fc.counters[0]):
        rows[n] = fc.ids[jj]
        mark[rows[n]] = True
        n += 1
    for r in range(sn.offsets[p], sn.offsets[p + 1]):
        j = sn.target_of[sn.track[r]]
        if not mark[j]:
            rows[n] = j
            mark[j] = True
            n += 1
    for i in range(n):
        mark[rows[i]] = False
    return n


@njit
def restore(st: Any, fc: Any) -> None:
    """``st.work`` as ``fc`` on every row the period's steps read or write
    (``st.rows[:st.sizes[1]]``), the active list, the per-node state and the counters. (The
    steps leave their scratch marks cleared, so no other row is read.)"""
    work = st.work
    for i in range(st.sizes[1]):
        _copy_row(work, fc, st.rows[i])
    for jj in range(fc.counters[0]):
        work.ids[jj] = fc.ids[jj]
    work.counters[0] = fc.counters[0]
    work.counters[1] = fc.counters[1]
    for k in range(fc.last_selected.shape[0]):
        work.last_selected[k] = fc.last_selected[k]


@njit
def cost_after(st: Any, fc: Any, prm: Any, sn: Any, p: int, subset: IntArray) -> float:
    """GOSPA^p (localisation + missed + false) between the live targets
    (``st.x[:st.sizes[0]]``) and the FC's tracks right after period ``p`` with the reports
    of ``subset``: the FC's own :func:`~crnsim.fusion_center.apply` on the copy ``st.work``
    (:func:`prepare` first, once per period)."""
    restore(st, fc)
    rec = st.rec
    rec.used[0] = 0
    rec.used[1] = 0
    fcm.apply(st.work, prm, sn, p, 0, subset, rec, st.rep)
    y = rec.track_pos[: rec.used[0]]
    loc, missed, false, _ = _parts(
        st.x[: st.sizes[0]], y, st.constants[0], st.constants[1], st.work_ids
    )
    return loc + missed + false


@njit
def greedy_into(st: Any, fc: Any, prm: Any, sn: Any, p: int, out: IntArray) -> None:
    """C times, the node whose addition leaves the lowest GOSPA (ties: lowest index)."""
    m = fc.last_selected.shape[0]
    taken = np.zeros(m, dtype=np.bool_)
    trial = st.subset
    for c in range(out.shape[0]):
        best = -1
        best_cost = math.inf
        for i in range(c):
            trial[i] = out[i]
        for k in range(m):
            if taken[k]:
                continue
            trial[c] = k
            v = cost_after(st, fc, prm, sn, p, trial[: c + 1])
            if best < 0 or v < best_cost:
                best, best_cost = k, v
        out[c] = best
        taken[best] = True


@njit
def exact_into(st: Any, fc: Any, prm: Any, sn: Any, p: int, out: IntArray) -> None:
    """The C-subset with the lowest GOSPA, every one tried in lexicographic order (ties: the
    first)."""
    m, n = fc.last_selected.shape[0], out.shape[0]
    comb = st.subset[:n]  # C_t of this period (at most the width st.subset has)
    for i in range(n):
        comb[i] = i
    best_cost = math.inf
    while True:
        v = cost_after(st, fc, prm, sn, p, comb)
        if v < best_cost:
            best_cost = v
            for i in range(n):
                out[i] = comb[i]
        i = n - 1
        while i >= 0 and comb[i] == m - n + i:
            i -= 1
        if i < 0:
            return
        comb[i] += 1
        for q in range(i + 1, n):
            comb[q] = comb[q - 1] + 1


#: The compiled state: the truth; (GOSPA cut-off c, order p, 1 if exact) (3,); the FC copy
#: and the record and reports its trial periods write; scratch for the live targets' positions,
#: GOSPA and a candidate set.
State = namedtuple("State", "truth constants work rec rep x work_ids subset rows mark sizes")


@njit
def prepare(st: Any, fc: Any, sn: Any, p: int) -> None:
    """Period ``p``'s live targets and the FC rows its steps touch, into ``st``."""
    st.sizes[0] = live_positions(st.truth, sn.cpis[p], st.x)
    st.sizes[1] = rows_read(st, fc, sn, p)


@njit
def choose(st: Any, fc: Any, prm: Any, sn: Any, p: int, out: IntArray) -> None:
    """The oracle's choice for period ``p`` into ``out`` (``fc`` is left as it is)."""
    prepare(st, fc, sn, p)
    if st.constants[2] != 0.0:
        exact_into(st, fc, prm, sn, p, out)
    else:
        greedy_into(st, fc, prm, sn, p, out)


@njit
def select_kernel(st: Any, fc: Any, prm: Any, sn: Any, p: int, t: int, available: Any,
                  out: IntArray) -> int:  # fmt: skip
    choose(st, fc, prm, sn, p, out)
    return out.shape[0]


@njit
def run(st: Any, fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, first: int, p: int,
        status: Any) -> int:  # fmt: skip
    return run_periods(select_kernel, no_observe, st, fc, prm, sn, rec, rep, first, p, status)


class Oracle(KernelPolicy):
    """The ground-truth reference (see the module doc).

    Parameters
    ----------
    exact_max
        Search every C-subset when there are at most this many (C(M, min(C, M))); else
        greedy. 0: always greedy.

    It has no ``select(view, rng)``: the truth it needs is in no View. The engine gives it
    the truth (``uses_ground_truth``) and runs its compiled kernels.
    """

    #: Marks results and reports: this policy is not feasible; the engine gives it the truth.
    uses_ground_truth = True

    def __init__(self, exact_max: int = EXACT_MAX) -> None:
        self.exact_max = exact_max

    def __repr__(self) -> str:
        return f"Oracle(exact_max={self.exact_max!r})"

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming a bad ``exact_max``."""
        check_exact_max(self.exact_max)

    def is_exact(self, scenario: Any) -> bool:
        """Whether it searches every C_t-subset in ``scenario``, for every C_t it can have."""
        m = scenario.n_nodes
        return all(math.comb(m, c) <= int(self.exact_max) for c in possible_capacities(scenario))

    def kernels(self, setting: Setting) -> Kernels:
        """The compiled form, with the run's ground truth."""
        self.validate()
        truth, sc = setting.truth, setting.scenario
        if truth is None:
            raise ConfigError("policy 'oracle' needs the truth: run it through crnsim.simulate")
        n_ids = max(int(truth.n_targets), 1)
        arrays = Truth(truth.first.astype(np.intp), truth.last.astype(np.intp),
                       truth.rows_start.astype(np.intp), truth.position)  # fmt: skip
        constants = np.array(
            [float(sc.gospa_cutoff), float(sc.gospa_order), float(self.is_exact(sc))]
        )
        state = State(
            arrays,
            constants,
            fcm.new_state(sc.n_nodes, n_ids, setting.node_positions),
            fcm.new_record(1, sc.n_selected, sc.n_nodes, n_ids),
            fcm.new_reports(setting.n_node_tracks),
            np.empty((n_ids, 2)),
            np.empty(8 * n_ids, dtype=np.int64),
            np.empty(sc.n_selected, dtype=np.intp),
            np.empty(n_ids, dtype=np.intp),
            np.zeros(n_ids, dtype=np.bool_),
            np.zeros(2, dtype=np.intp),
        )
        return Kernels(select_kernel, no_observe, state, sc.n_selected, run=run)
