"""The fusion center's loop over update periods, compiled, with every policy plugged in.

Two drivers run the same compiled steps of :mod:`crnsim.fusion_center` (poll, gather, apply):

* :func:`run_periods`, wholly compiled, for the built-in policies: each policy's selection
  and learning are its own compiled functions (``select_into``/``observe_into`` in its
  module), the very ones its Python methods call.
* :func:`python_period`, one period driven from Python, for any other policy: the FC steps
  are compiled, and only the policy's ``select``/``observe`` run as Python.

A run is fed the node stage's blocks as they come (:class:`FCRun`), so its memory is bounded
by the live tracks and the record of what was measured.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Generator
from enum import IntEnum
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim import fusion_center as fcm
from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.nodes import NodeBlock, NodeTracks
from crnsim.policies import aoi, distributed, full, info_gain, oracle, random, round_robin, ucb
from crnsim.policies.aoi import AoI
from crnsim.policies.base import Reports, View, active_hook, make_view
from crnsim.policies.distributed import AoII, DistRandom
from crnsim.policies.full import Full
from crnsim.policies.info_gain import InfoGain
from crnsim.policies.oracle import Oracle
from crnsim.policies.random import Random
from crnsim.policies.round_robin import RoundRobin
from crnsim.policies.ucb import UCB
from crnsim.scenario import Scenario
from crnsim.targets import Truth

IntArray = npt.NDArray[np.intp]


class Code(IntEnum):
    """The built-in policies the compiled loop runs."""

    AOI = 0
    UCB = 1
    RANDOM = 2
    ROUND_ROBIN = 3
    FULL = 4
    INFO_GAIN = 5
    ORACLE = 6
    DIST_RANDOM = 7
    AOII = 8


#: Codes of the policies in which the nodes push (the FC does not select).
DISTRIBUTED = (Code.DIST_RANDOM, Code.AOII)

# Slots of Kernel.fparams.
F_ALPHA, F_BETA, F_GAMMA, F_AGE_OFFSET, F_C, F_MEAN_REWARD, F_INDEX, F_QUALITY = range(8)
F_DELTA, F_ETA, F_CAP, F_CAPACITY, F_THRESHOLD, F_MISS = range(8, 14)


#: A built-in policy as the compiled loop takes it: its code; float parameters (F_*); AoI's
#: method; learned state (UCB counts and means, round-robin's next node, AoII's thresholds
#: θ (M,) and wrong-for counts per node track (P,)); a block's pre-drawn uniforms (random,
#: distributed); the truth (oracle only; empty otherwise).
Kernel = namedtuple(
    "Kernel",
    "code fparams method counts means next_node uniforms theta wrong_for truth",
)


def compiled_kernel(policy: Any, sc: Scenario, n_tracks: int = 0, truth: Any = None) -> Any:
    """The compiled loop's form of ``policy``, or None if it has none.

    Exactly the classes crnsim ships (a subclass may change behaviour, so it runs as the
    Python policy it is). Exact coverage whose C-subsets exceed the enumeration limit solves
    an integer program each period, in Python, so it too runs through the Python driver.
    ``n_tracks`` (node tracks of the run) and ``truth`` serve AoII and the oracle.
    """
    m = sc.n_nodes
    fp = np.zeros(14)
    fp[F_ALPHA], fp[F_BETA], fp[F_GAMMA] = sc.alpha, sc.beta, sc.gamma
    fp[F_DELTA] = sc.n_selected / m
    fp[F_CAPACITY] = sc.n_selected
    fp[F_THRESHOLD] = sc.flag_threshold
    fp[F_MISS] = sc.region_size / 2.0
    method = 0
    kind = type(policy)
    wrong_for = np.zeros(0)
    empty_i, empty_f = np.zeros(0, dtype=np.intp), np.zeros((0, 2))
    truth_arrays = Truth(empty_i, empty_i, empty_i, empty_f)
    if kind is AoI:
        if policy.method == "coverage" and not aoi.enumerable(m, sc.n_selected):
            return None
        policy.validate()
        code = Code.AOI
        fp[:3] = policy.constants(sc)
        fp[F_AGE_OFFSET] = 1.0 if policy.age == "incremented" else 0.0
        fp[F_INDEX] = aoi.INDEX_CODES[policy.index]
        fp[F_QUALITY] = float(policy.quality)
        method = aoi.METHOD_CODES[policy.method]
    elif kind is UCB:
        policy.reset()  # validates c and reward
        code = Code.UCB
        fp[F_C] = float(policy.c)
        fp[F_MEAN_REWARD] = policy.reward == "mean"
    elif kind is Random:
        code = Code.RANDOM
    elif kind is RoundRobin:
        code = Code.ROUND_ROBIN
    elif kind is Full:
        code = Code.FULL
    elif kind is InfoGain:
        code = Code.INFO_GAIN
        fp[F_C] = info_gain.unknown_precision(sc)
    elif kind is Oracle:
        if truth is None:
            raise ConfigError("policy 'oracle' needs the truth: run it through crnsim.simulate")
        code = Code.ORACLE
        truth_arrays = Truth(
            truth.first.astype(np.intp),
            truth.last.astype(np.intp),
            truth.rows_start.astype(np.intp),
            truth.position,
        )
    elif kind is DistRandom or kind is AoII:
        policy.validate()
        code = Code.DIST_RANDOM if kind is DistRandom else Code.AOII
        fp[F_CAP] = policy.overflow == "cap"
        fp[F_ETA] = float(getattr(policy, "eta", 0.0))
        wrong_for = np.zeros(n_tracks)
    else:
        return None
    return Kernel(int(code), fp, method, np.zeros(m, dtype=np.intp), np.zeros(m),
                  np.zeros(1, dtype=np.intp), np.zeros((0, m)), np.ones(m), wrong_for,
                  truth_arrays)  # fmt: skip


#: One block of the node stage as the kernels take it, plus each node track's description.
Snapshots = namedtuple(
    "Snapshots", "cpis last_event offsets track state cov node_of target_of sigma_of"
)


def snapshots(block: NodeBlock, tracks: NodeTracks) -> Any:
    return Snapshots(
        block.update_cpis,
        block.last_event,
        block.snapshot_offsets,
        block.snap_track,
        block.snap_state,
        block.snap_cov,
        tracks.node,
        tracks.target,
        tracks.variance,
    )


@njit
def _select(
    pk: Any, fc: Any, prm: Any, sn: Any, cpi: int, t: int, p: int, available: Any, sel: IntArray
) -> int:  # pragma: no cover - compiled
    """Step 2 for a built-in policy, into ``sel``; returns |K[t]| (C, but for the distributed
    policies, in which the nodes that push form K[t])."""
    n_sel = int(pk.fparams[F_CAPACITY])
    if pk.code == Code.DIST_RANDOM or pk.code == Code.AOII:
        m = available.shape[0]
        u = pk.uniforms[p]
        if pk.code == Code.DIST_RANDOM:
            n = distributed.random_into(u[:m], pk.fparams[F_DELTA], sel)
        else:
            n = distributed.aoii_into(fc, sn, p, pk.wrong_for, pk.theta, u[:m],
                                      pk.fparams[F_THRESHOLD], sel)  # fmt: skip
        if pk.fparams[F_CAP] != 0.0:
            n = distributed.cap_into(sel, n, n_sel, u[m:])
        return n
    if pk.code == Code.ORACLE:
        oracle.select_into(fc, cpi, sn, p, pk.truth, pk.fparams[F_MISS], available,
                           pk.fparams[F_ALPHA], sel[:n_sel])  # fmt: skip
        return n_sel
    sel = sel[:n_sel]
    if pk.code == Code.AOI:
        m = available.shape[0]
        ages, vis, var, _ = fcm.gathered(fc, prm, cpi, m, False)
        w = np.empty((m, ages.shape[0]))
        nw = np.empty(m)
        aoi.weights_into(
            available,
            ages,
            vis,
            var,
            pk.fparams[0],
            pk.fparams[1],
            pk.fparams[2],
            pk.fparams[3],
            int(pk.fparams[6]),
            pk.fparams[7],
            sel.shape[0],
            w,
            nw,
        )
        aoi.solve_into(pk.method, w, sel.shape[0], nw, sel)
    elif pk.code == Code.INFO_GAIN:
        _, vis, var, s_j = fcm.gathered(fc, prm, cpi, available.shape[0], True)
        info_gain.select_into(available, vis, var, s_j, pk.fparams[0], pk.fparams[4], sel)
    elif pk.code == Code.UCB:
        ucb.select_into(available, pk.counts, pk.means, t, pk.fparams[4], sel)
    elif pk.code == Code.RANDOM:
        random.select_into(pk.uniforms[p], sel)
    elif pk.code == Code.ROUND_ROBIN:
        round_robin.select_into(pk.next_node[0] % available.shape[0], available.shape[0], sel)
    else:
        full.select_into(available, sel)
    return n_sel


@njit
def _observe(pk: Any, sel: IntArray, rep: Any) -> None:  # pragma: no cover - compiled
    """What a built-in policy learns after the period (UCB's rewards, the cycle's advance)."""
    if pk.code == Code.UCB:
        n = rep.n[0]
        ucb.observe_into(
            pk.counts, pk.means, sel, rep.node[:n], rep.variance[:n], rep.n[1], pk.fparams[5] != 0.0
        )
    elif pk.code == Code.ROUND_ROBIN and sel.shape[0] > 0:
        pk.next_node[0] = sel[sel.shape[0] - 1] + 1
    elif pk.code == Code.AOII:
        distributed.adapt(pk.theta, sel, pk.fparams[F_DELTA], pk.fparams[F_ETA])


@njit
def run_periods(
    fc: Any, prm: Any, sn: Any, rec: Any, rep: Any, pk: Any, first_period: int, p_start: int
) -> int:  # pragma: no cover - compiled
    """Run the block's update periods from ``p_start`` on with a built-in policy.

    Returns the index of the first period not run: the block's end, or a period for which
    ``rec`` has no room (the caller grows it and calls again from there).
    """
    n_sel = rec.selected.shape[1]
    flag_hold = int(prm[fcm.P_FLAG_HOLD])
    sel = np.empty(n_sel, dtype=np.intp)
    for p in range(p_start, sn.cpis.shape[0]):
        if not fcm.has_room(fc, sn, p, rec):
            return p
        i = first_period + p
        cpi = sn.cpis[p]
        available = rec.available[i]
        fcm.poll(fc, sn.last_event[p], cpi, flag_hold, available)
        n = _select(pk, fc, prm, sn, cpi, i + 1, p, available, sel)
        fcm.apply(fc, prm, sn, p, i, sel[:n], rec, rep)
        _observe(pk, sel[:n], rep)
    return sn.cpis.shape[0]


#: status of :func:`python_periods`: [resume at, selection problem, current period,
#: last period applied (−1: none)].
RESUME, PROBLEM, CURRENT, APPLIED = range(4)


@njit
def python_periods(
    fc: Any,
    prm: Any,
    sn: Any,
    rec: Any,
    rep: Any,
    first_period: int,
    p_start: int,
    sel: IntArray,
    status: IntArray,
) -> Any:  # pragma: no cover - compiled
    """The block's update periods from ``p_start`` on, for a policy that runs as Python.

    A compiled generator: for each period it polls and gathers what the FC knows, yields
    (ages, visibility, variances) — fresh arrays, which the policy may keep — and, when
    resumed, applies the selection the caller wrote into ``sel``. So the FC's state stays
    in compiled code for the whole block and the caller pays only for the policy's own
    calls. It stops early, with ``status[RESUME]`` at the period, when ``rec`` lacks room,
    or with ``status[PROBLEM]`` set when the selection is out of range (1) or repeated (2).
    """
    flag_hold = int(prm[fcm.P_FLAG_HOLD])
    m = rec.available.shape[1]
    for p in range(p_start, sn.cpis.shape[0]):
        if not fcm.has_room(fc, sn, p, rec):
            status[RESUME] = p
            return
        i = first_period + p
        fcm.poll(fc, sn.last_event[p], sn.cpis[p], flag_hold, rec.available[i])
        ages, vis, var, s_j = fcm.gathered(fc, prm, sn.cpis[p], m, True)
        status[CURRENT] = p
        yield ages, vis, var, s_j
        problem = fcm.check_selection(sel, m, fc.chosen)
        if problem:
            status[PROBLEM] = problem
            return
        fcm.apply(fc, prm, sn, p, i, sel, rec, rep)
        status[APPLIED] = p
    status[RESUME] = sn.cpis.shape[0]


class FCRun:
    """The fusion center and the policy of one run, fed the node stage block by block.

    Parameters
    ----------
    scenario
        The configuration (its FC fields: capacity, fusion, ages, α, β, γ, ...).
    policy
        The policy object; ``reset()`` has been called.
    rng
        The policy stream.
    tracks
        The node tracks of the run.
    n_ids, n_periods
        Target ids and update periods of the run.
    truth
        The ground truth, for the ``oracle`` only.
    """

    def __init__(
        self,
        scenario: Scenario,
        policy: Any,
        rng: np.random.Generator,
        tracks: NodeTracks,
        n_ids: int,
        n_periods: int,
        truth: Any = None,
    ) -> None:
        sc = scenario
        self.scenario, self.policy, self.rng, self.tracks = sc, policy, rng, tracks
        self.name = type(policy).__name__
        self.kernel = compiled_kernel(policy, sc, tracks.size, truth)
        if self.kernel is None and getattr(policy, "distributed", False):
            raise ConfigError(
                f"{self.name}: a distributed policy runs only as the class crnsim ships"
            )
        self.fc = fcm.new_state(sc.n_nodes, n_ids)
        self.prm = fcm.fc_params(sc)
        per_period = max(int(sc.mean_targets) + 8, 16)
        width = sc.n_nodes if self.kernel is not None and self.kernel.code in DISTRIBUTED else (
            sc.n_selected
        )  # fmt: skip
        self.rec = fcm.new_record(
            n_periods, width, sc.n_nodes, min(n_periods, 1 << 14) * per_period
        )
        self.observe = active_hook(policy, "observe")  # None: nothing to call after a period
        #: Keep each period's reports in ``last_reports`` even without an ``observe`` hook
        #: (an environment passes them on); else a policy without one skips the copies.
        self.keep_reports = False
        self.last_reports: Reports | None = None

    def advance(self, block: NodeBlock) -> None:
        """Run the update periods of one block of the node stage."""
        if self.kernel is None:
            views = self.views(block)
            try:
                view = next(views)
                while True:
                    view = views.send(self.policy.select(view, self.rng))
            except StopIteration:
                return
        sn = snapshots(block, self.tracks)
        n_periods = block.update_cpis.size
        if n_periods == 0:
            return
        rep = fcm.new_reports(int(np.diff(block.snapshot_offsets).max()))
        pk = self.kernel
        if pk.code == Code.RANDOM:  # the same draws, in the same order, as Random.select
            pk = self.kernel = pk._replace(
                uniforms=self.rng.random((n_periods, self.scenario.n_nodes))
            )
        elif pk.code in DISTRIBUTED:  # per node: whether to push, and its place under a cap
            pk = self.kernel = pk._replace(
                uniforms=self.rng.random((n_periods, 2 * self.scenario.n_nodes))
            )
        p = 0
        while p < n_periods:
            p = run_periods(self.fc, self.prm, sn, self.rec, rep, pk, block.first_period, p)
            if p < n_periods:
                self._grow(sn, p)

    def _grow(self, sn: Any, p: int) -> None:
        need = int(self.fc.counters[0] + sn.offsets[p + 1] - sn.offsets[p])
        self.rec = fcm.grow_record(self.rec, need)

    def views(self, block: NodeBlock) -> Generator[View, Any, None]:
        """The block's update periods driven from outside: yields each period's View, and
        takes the selection back through ``send``.

        The FC steps run compiled (:func:`python_periods`); the policy's ``observe``, if it
        has one, is called after each period. This is how a Python policy runs, and how an
        environment steps (:mod:`crnsim.envs`).
        """
        sc, fc = self.scenario, self.fc
        sn = snapshots(block, self.tracks)
        n_periods = block.update_cpis.size
        if n_periods == 0:
            return
        rep = fcm.new_reports(int(np.diff(block.snapshot_offsets).max()))
        first_period = block.first_period
        sel = np.zeros(sc.n_selected, dtype=np.intp)
        status = np.zeros(4, dtype=np.intp)
        observed = -1
        p = 0
        while p < n_periods:
            self._grow(sn, p)
            rec = self.rec
            status[:] = (n_periods, 0, -1, -1)
            for ages, vis, var, s_j in python_periods(
                fc, self.prm, sn, rec, rep, first_period, p, sel, status
            ):
                if status[APPLIED] > observed:
                    observed = int(status[APPLIED])
                    self._observe(first_period + observed, rep)
                i = first_period + int(status[CURRENT])
                n_act = int(fc.counters[0])
                view = make_view(
                    t=i + 1,
                    cpi=int(sn.cpis[status[CURRENT]]),
                    capacity=sc.n_selected,
                    available=rec.available[i].copy(),
                    track_ids=fc.ids[:n_act].copy(),
                    ages=ages,
                    visibility=vis,
                    variances=var,
                    scenario=sc,
                    track_variance=s_j,
                )
                answer = yield view
                sel[:] = selection(answer, sc.n_selected, self.name)
            if status[PROBLEM]:
                what = (
                    f"a node outside [0, {sc.n_nodes})"
                    if status[PROBLEM] == 1
                    else "repeated nodes"
                )
                raise RuntimeError(f"{self.name}.select returned {what}: {sel.tolist()}")
            if status[APPLIED] > observed:
                observed = int(status[APPLIED])
                self._observe(first_period + observed, rep)
            p = int(status[RESUME])

    def _observe(self, i: int, rep: Any) -> None:
        """Keep period ``i``'s reports (``last_reports``) and pass them to ``observe``."""
        if self.observe is None and not self.keep_reports:
            return
        n = int(rep.n[0])
        self.last_reports = Reports(
            t=i + 1,
            selected=self.rec.selected[i].copy(),
            node=rep.node[:n].copy(),
            track_id=rep.track_id[:n].copy(),
            variance=rep.variance[:n].copy(),
            n_tracks=int(rep.n[1]),
        )
        if self.observe is not None:
            self.observe(self.last_reports)

    def finish(self) -> Any:
        """The record, trimmed; the learned state is written back to the policy object."""
        pk = self.kernel
        if pk is not None and pk.code == Code.UCB:
            self.policy.counts_, self.policy.mean_reward_ = pk.counts, pk.means
        if pk is not None and pk.code == Code.ROUND_ROBIN and self.rec.selected.shape[0]:
            self.policy.next_ = int(pk.next_node[0])
        return self.rec


def selection(selected: Any, capacity: int, name: str) -> IntArray:
    """A policy's answer as a fresh (C,) intp array, or ``RuntimeError`` naming what is wrong.

    Always a copy: a policy may reuse one output array from period to period, and the
    record must keep what it answered each time.
    """
    arr = np.asarray(selected)
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):  # signed or unsigned ints
        raise RuntimeError(f"{name}.select must return a 1-D array of integers, got {arr!r}")
    if arr.size != capacity:
        raise RuntimeError(f"{name}.select returned {arr.size} nodes, expected capacity {capacity}")
    return np.array(arr, dtype=np.intp, copy=True)
