"""The fusion center's loop over update periods, with any policy plugged in.

Two drivers run the same compiled steps of :mod:`crnsim.fusion_center` (poll, gather, apply):

* :func:`crnsim.engine.periods.run_periods`, wholly compiled, for a policy with compiled
  kernels (:mod:`crnsim.policies.compiled`): every built-in policy, and a user's written
  with ``numba.njit``. The loop takes the kernels as arguments and names no policy.
* :func:`python_periods`, a compiled generator driven from Python, for any other policy:
  the FC steps are compiled, and only the policy's ``select``/``observe`` run as Python.

A run is fed the node stage's blocks as they come (:class:`FCRun`), so its memory is bounded
by the live tracks and the record of what was measured.
"""

from __future__ import annotations

import re
from collections import namedtuple
from collections.abc import Generator
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim import fusion_center as fcm
from crnsim.engine import periods
from crnsim.engine.jit import COMPILE_ERRORS, njit
from crnsim.errors import ConfigError, PolicyError, qualified_name, raise_user_error
from crnsim.model.base import own_stream
from crnsim.nodes import NodeBlock, NodeTracks
from crnsim.policies.base import Reports, View, active_hook, make_view
from crnsim.policies.compiled import Setting, kernels_of
from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]


#: One block of the node stage as the kernels take it, plus each node track's description.
Snapshots = namedtuple(
    "Snapshots", "cpis last_event offsets track state cov var node_of target_of capacity"
)


def snapshots(block: NodeBlock, tracks: NodeTracks, capacity: IntArray) -> Any:
    """The block's snapshots, with ``capacity`` (P,): C_t of each of its update periods."""
    return Snapshots(
        block.update_cpis,
        block.last_event,
        block.snapshot_offsets,
        block.snap_track,
        block.snap_state,
        block.snap_cov,
        block.snap_var,
        tracks.node,
        tracks.target,
        capacity,
    )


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
) -> Any:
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
        k = sn.capacity[p]  # C_t: the caller wrote K[t] into sel[:k]
        problem = fcm.check_selection(sel[:k], m, fc.chosen)
        if problem:
            status[PROBLEM] = problem
            return
        fcm.apply(fc, prm, sn, p, i, sel[:k], rec, rep)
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
    nodes
        The nodes' positions (M, 2), known to the FC; None on a network without positions.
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
        nodes: Any = None,
    ) -> None:
        sc = scenario
        self.scenario, self.policy, self.rng, self.tracks = sc, policy, rng, tracks
        #: The nodes' positions, this run's own read-only copy (a policy cannot move them).
        self.nodes = None if nodes is None else np.array(nodes, dtype=np.float64)
        if self.nodes is not None:
            self.nodes.flags.writeable = False
        self.name = qualified_name(policy)  # module.Class, in messages
        given = truth if getattr(policy, "uses_ground_truth", False) else None
        #: The policy's compiled kernels, or None: it runs through the Python driver.
        try:
            self.kernels = kernels_of(policy, Setting(sc, tracks.size, given, self.nodes))
        except BaseException as exc:  # a user's kernels() is the user's code
            raise_user_error(exc, policy, "kernels")
        self.state = None if self.kernels is None else self.kernels.state
        #: The nodes push (a distributed policy): K[t] varies in size; else it is C.
        self.pushes = bool(getattr(policy, "distributed", False))
        self.fc = fcm.new_state(sc.n_nodes, n_ids, self.nodes)
        self.prm = fcm.fc_params(sc)
        per_period = max(int(sc.mean_targets) + 8, 16)
        width = sc.n_selected if self.kernels is None else self.kernels.width
        self.rec = fcm.new_record(
            n_periods, width, sc.n_nodes, min(n_periods, 1 << 14) * per_period
        )
        #: C_t of every update period of the run (the capacity's own stream, the same for
        #: every policy of a seed); min(C, M) in each for a fixed capacity.
        self.c_t = per_period_capacity(sc, rng, n_periods, width)
        self.observe = active_hook(policy, "observe")  # None: nothing to call after a period
        #: Keep each period's reports in ``last_reports`` even without an ``observe`` hook
        #: (an environment passes them on); else a policy without one skips the copies.
        self.keep_reports = False
        self.last_reports: Reports | None = None

    def advance(self, block: NodeBlock) -> None:
        """Run the update periods of one block of the node stage."""
        if self.kernels is None:
            views = self.views(block)
            try:
                view = next(views)
                while True:
                    try:  # a user's error, even StopIteration, is named, never taken as the end
                        answer = self.policy.select(view, self.rng)
                    except BaseException as exc:
                        raise_user_error(exc, self.policy, "select", view.t)
                    view = views.send(answer)
            except StopIteration:
                return
        sn = self._snapshots(block)
        n_periods = block.update_cpis.size
        if n_periods == 0:
            return
        rep = fcm.new_reports(int(np.diff(block.snapshot_offsets).max()))
        k = self.kernels
        if k.block is not None:
            try:
                self.state = k.block(self.state, self.rng, n_periods)
            except BaseException as exc:
                raise_user_error(exc, self.policy, "kernels().block")
        run = k.run or partial(periods.run_periods_uncached, k.select, k.observe)
        status = np.zeros(3, dtype=np.intp)
        status[periods.EXACT] = not self.pushes
        p = 0
        while p < n_periods:
            try:
                p = run(self.state, self.fc, self.prm, sn, self.rec, rep, block.first_period,
                        p, status)  # fmt: skip
            except COMPILE_ERRORS as exc:
                if _is_crnsims(k.select):
                    raise  # crnsim's own kernels: a bug of crnsim's, not the user's
                raise ConfigError(
                    f"{self.name}'s compiled kernels do not compile with the engine's "
                    f"arguments (see crnsim.policies.compiled): {_compile_message(exc)}"
                ) from exc
            except BaseException as exc:  # raised in a user's compiled select or observe
                raise_user_error(exc, self.policy, "compiled select/observe")
            if status[periods.PROBLEM]:
                t = block.first_period + int(status[periods.PERIOD]) + 1
                raise PolicyError(
                    f"{self.name}'s compiled select returned {_problem(status, self)} in "
                    f"update period {t}",
                    owner=self.name,
                    method="select",
                    period=t,
                )
            if p < n_periods:
                self._grow(sn, p)

    def _snapshots(self, block: NodeBlock) -> Any:
        first = block.first_period
        return snapshots(block, self.tracks, self.c_t[first : first + block.update_cpis.size])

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
        sn = self._snapshots(block)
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
                    capacity=int(sn.capacity[status[CURRENT]]),
                    available=rec.available[i].copy(),
                    track_ids=fc.ids[:n_act].copy(),
                    ages=ages,
                    visibility=vis,
                    variances=var,
                    scenario=sc,
                    track_variance=s_j,
                    node_positions=self.nodes,
                    track_positions=fc.state[fc.ids[:n_act], :2],
                )
                answer = yield view
                sel[: view.capacity] = selection(answer, view.capacity, self.name, view.t)
            if status[PROBLEM]:
                what = (
                    f"a node outside [0, {sc.n_nodes})"
                    if status[PROBLEM] == 1
                    else "repeated nodes"
                )
                t = first_period + int(status[CURRENT]) + 1
                msg = f"{self.name}.select in update period {t} returned {what}: {sel.tolist()}"
                raise PolicyError(msg, owner=self.name, method="select", period=t)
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
            selected=self.rec.selected[i, : self.rec.counts[i, 4]].copy(),  # K[t], not the -1s
            node=rep.node[:n].copy(),
            track_id=rep.track_id[:n].copy(),
            variance=rep.variance[:n].copy(),
            n_tracks=int(rep.n[1]),
        )
        if self.observe is not None:
            try:
                self.observe(self.last_reports)
            except BaseException as exc:
                raise_user_error(exc, self.policy, "observe", i + 1)

    def finish(self) -> Any:
        """The record, trimmed; the learned state is written back to the policy object."""
        if self.kernels is not None and self.kernels.finish is not None:
            try:
                self.kernels.finish(self.state)
            except BaseException as exc:
                raise_user_error(exc, self.policy, "kernels().finish")
        return self.rec


def per_period_capacity(
    sc: Scenario, rng: np.random.Generator, n_periods: int, width: int
) -> IntArray:
    """C_t of each of the run's update periods: the capacity component's, drawn from its own
    stream (a child of the policy stream's seed), or ``width`` in each (a fixed capacity; a
    distributed policy's width)."""
    comp = sc.components.capacity
    drawn = comp.per_period(own_stream(rng, "capacity"), n_periods, sc.n_nodes, sc.dt)
    if drawn is None:
        return np.full(n_periods, width, dtype=np.intp)
    return np.minimum(drawn, width).astype(np.intp)


def _compile_message(exc: BaseException) -> str:
    """The telling line of numba's many-line compile error (colours and frames dropped)."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip() for line in str(exc).splitlines()]
    skip = ("Failed in ", "During:", "File ", "<source", "^", "def ")
    telling = [line for line in lines if line and not line.startswith(skip)]
    text = telling[0] if telling else type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _is_crnsims(fn: Any) -> bool:
    """Whether a compiled function is one of crnsim's own (its module is in the package)."""
    module = getattr(getattr(fn, "py_func", fn), "__module__", "") or ""
    return module == "crnsim" or module.startswith("crnsim.")


def _problem(status: Any, run: FCRun) -> str:
    """What was wrong with a compiled selection (``periods.run_periods``' status)."""
    code = int(status[periods.PROBLEM])
    width = run.rec.selected.shape[1]
    if code == 1:
        return f"a node outside [0, {run.scenario.n_nodes})"
    if code == 2:
        return "repeated nodes"
    if code == 4:
        return f"a count other than C = {width} (only distributed policies push a varying number)"
    return f"a count below 0 or above its width ({width})"


def selection(selected: Any, capacity: int, name: str, t: int | None = None) -> IntArray:
    """A policy's answer as a fresh (C,) intp array, or :class:`PolicyError` (a
    ``RuntimeError``) naming what is wrong and the update period ``t``.

    Always a copy: a policy may reuse one output array from period to period, and the
    record must keep what it answered each time.
    """
    try:
        arr = np.asarray(selected)
    except Exception:  # e.g. a ragged list
        arr = np.asarray([[]])
    wrong = f"returned {arr.size} nodes, expected capacity {capacity}"
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):  # signed or unsigned ints
        wrong = f"must return a 1-D array of integers, got {' '.join(repr(selected).split())}"
    elif arr.size == capacity:
        return np.array(arr, dtype=np.intp, copy=True)
    place = f" in update period {t}" if t is not None else ""
    raise PolicyError(f"{name}.select{place} {wrong[:200]}", owner=name, method="select", period=t)
