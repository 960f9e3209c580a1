"""One run of the network: scene, nodes and fusion center, CPI by CPI.

Four independent random streams come from one seed through ``SeedSequence.spawn``: the
scene (births, motion, turns, retirements, visibility, variances), the update schedule, the
nodes' measurement noise and the policy. None of the first three depends on the policy or
the capacity, so for one seed every policy faces the same targets and the same measurements
(common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from crnsim import _kernels, kalman
from crnsim.fusion_center import FusionCenter
from crnsim.metrics import RawRecord, Recorder, build_tables, error_ecdf, summarize
from crnsim.nodes import NodeHistory, simulate_nodes, use_kernel
from crnsim.policies import AGES, UCB, AoI, Full, Policy, Random, RoundRobin, make_policy
from crnsim.policies.base import make_view, validate_selection
from crnsim.policies.ucb import REWARDS
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory, simulate_targets

#: Names of the independent random streams, in the order they are spawned from the seed.
STREAMS = ("scene", "schedule", "noise", "policy")


def streams(seed: int | np.random.SeedSequence) -> dict[str, np.random.Generator]:
    """The run's independent generators, spawned from one seed."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return {
        name: np.random.default_rng(child)
        for name, child in zip(STREAMS, ss.spawn(len(STREAMS)), strict=True)
    }


@dataclass(eq=False)
class RunResult:
    """The tables of one run.

    Attributes
    ----------
    scenario : Scenario
        The configuration actually run (``capacity`` is M for the ``full`` policy).
    policy : str
        Name of the policy.
    seed : int
        The run's seed.
    periods : DataFrame
        One row per update period: ``t``, ``cpi``, ``n_targets``, ``n_tracks``,
        ``n_missed``, ``n_unobservable``, ``mean_age``, ``mean_error``, ``frac_under_5m``,
        ``n_available``, ``n_reports``, ``n_started``, ``n_retired``, ``selected`` and
        ``available`` (lists of node indices).
    errors : DataFrame
        One row per (update period, FC track whose target is alive): ``t``, ``track_id``,
        ``error`` (m), ``age``.
    peaks : DataFrame
        One row per age reset: ``t``, ``track_id``, ``peak_age`` (the age just before).
    nodes : DataFrame
        Per node: ``node``, ``times_selected``, ``times_available``, ``frac_selected``,
        ``frac_available``.
    trace : dict of DataFrame or None
        With ``trace=True``: per-CPI ``truth``, ``measurements``, ``node_tracks``, ``flags``.
    """

    scenario: Scenario
    policy: str
    seed: int
    periods: pd.DataFrame
    errors: pd.DataFrame
    peaks: pd.DataFrame
    nodes: pd.DataFrame
    trace: dict[str, pd.DataFrame] | None = None
    _summary: dict[str, float] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, float]:
        """mean_error, frac_under_5m, mean_age, mean_peak_age, mean_missed."""
        if not self._summary:
            self._summary = summarize(self.periods, self.peaks)
        return dict(self._summary)

    def ecdf(self, thresholds: Any) -> np.ndarray:
        """Time-averaged fraction of active tracks with error under each threshold (m)."""
        return error_ecdf(self.errors, thresholds)


def policy_name(policy: Any) -> str:
    """A short name for a policy object or name."""
    if isinstance(policy, str):
        return policy
    name = getattr(policy, "name", None)
    return name if isinstance(name, str) else type(policy).__name__


def simulate(
    scenario: Scenario | None = None,
    policy: str | Policy = "aoi",
    seed: int = 0,
    trace: bool = False,
    engine: str = "auto",
) -> RunResult:
    """Simulate one run of the network.

    Parameters
    ----------
    scenario
        The configuration; defaults to ``Scenario()`` (the paper's Table I).
    policy
        A policy name (``"aoi"``, ``"ucb"``, ``"random"``, ``"round-robin"``, ``"full"``) or
        an object with ``select(view, rng)``. ``reset()`` is called on it first, if present.
    seed
        Fixes the run bit for bit.
    trace
        Also keep per-CPI tables of truth, measurements, node tracks and flags.
    engine
        Node-filter engine: ``"auto"`` (numba if installed), ``"numpy"`` or ``"numba"``.
        All give bit-identical results.
    """
    sc, pol = prepare(scenario if scenario is not None else Scenario(), policy)
    rng = streams(seed)
    truth, history = simulate_network(sc, rng, trace=trace, engine=engine)
    return run_fusion_center(
        sc, truth, history, pol, rng["policy"], seed=seed, trace=trace, engine=engine
    )


def prepare(scenario: Scenario, policy: str | Policy) -> tuple[Scenario, Any]:
    """The policy object for ``policy``, and the scenario it runs with (C = M for ``full``)."""
    pol: Any = make_policy(policy) if isinstance(policy, str) else policy
    if isinstance(pol, Full):
        scenario = scenario.replace(capacity=scenario.n_nodes)
    return scenario, pol


#: Scenario fields that only the fusion center and the policy read; every other field shapes
#: the policy-independent network (truth, schedule, nodes).
FC_FIELDS = frozenset(
    {
        "capacity",
        "alpha",
        "beta",
        "gamma",
        "fusion",
        "age_unit",
        "between_updates",
        "report_variance",
    }
)


def simulate_network(
    scenario: Scenario,
    rng: dict[str, np.random.Generator],
    *,
    trace: bool = False,
    engine: str = "auto",
) -> tuple[TargetHistory, NodeHistory]:
    """The policy-independent part of a run: ground truth, update schedule and nodes.

    It depends on no FC field of the scenario (capacity, fusion, ages, α, β, γ, ...), so one
    result can serve every policy and capacity of a seed.
    """
    truth = simulate_targets(scenario, rng["scene"])
    is_update = rng["schedule"].random(scenario.n_cpi) < scenario.update_prob
    history = simulate_nodes(scenario, truth, is_update, rng["noise"], trace=trace, engine=engine)
    return truth, history


def run_fusion_center(
    scenario: Scenario,
    truth: TargetHistory,
    history: NodeHistory,
    policy: Any,
    rng: np.random.Generator,
    *,
    seed: int = 0,
    trace: bool = False,
    engine: str = "auto",
) -> RunResult:
    """Run the fusion center and the policy over a precomputed network history.

    With ``engine`` "auto" (numba installed) or "numba", the policies that have a compiled
    form (:func:`compiled_policy`) run in the compiled fusion center; every other policy,
    and ``engine="numpy"``, runs the Python one. Both give bit-identical results.
    """
    sc = scenario
    m = sc.n_nodes
    if hasattr(policy, "reset"):
        policy.reset()
    last_event = _last_true(history.interesting)
    code = compiled_policy(policy)
    if code is not None and use_kernel(engine):
        raw = _run_compiled(sc, truth, history, policy, code, last_event, rng)
        return _result(sc, truth, history, policy, raw, last_event, seed, trace)
    fc = FusionCenter(sc)
    cpis = history.update_cpis
    recorder = Recorder(m, sc.n_selected)

    # Flags in closed form, equivalent to Algorithm 1 (docs/model.md): A_k is raised iff
    # node k had an interesting CPI after its last selection and fewer than a_max CPIs ago.
    last_selected = np.full(m, -1, dtype=np.intp)
    for i, cpi in enumerate(cpis.tolist()):
        last = last_event[cpi]
        available = (last > last_selected) & (cpi - last < sc.flag_hold)
        upd = fc.update(
            t=i + 1,
            cpi=cpi,
            available=available,
            policy=policy,
            rng=rng,
            nodes=history,
            snapshot=history.snapshot(i),
            n_ids=truth.n_targets,
        )
        last_selected[upd.selected] = cpi
        recorder.record(upd, fc)
    return _result(sc, truth, history, policy, recorder.raw(), last_event, seed, trace)


def compiled_policy(policy: Any) -> int | None:
    """The compiled fusion center's code for ``policy``, or None if it has none.

    Exactly the classes crnsim ships (not subclasses, which may change behaviour): AoI with
    the greedy-matching solver, UCB, random selection, round-robin and full feedback.
    """
    if type(policy) is AoI and policy.method == "greedy-matching" and policy.age in AGES:
        return _kernels.POLICY_AOI_GREEDY
    if type(policy) is RoundRobin:
        return _kernels.POLICY_ROUND_ROBIN
    if type(policy) is Full:
        return _kernels.POLICY_FULL
    if type(policy) is UCB and policy.reward in REWARDS:
        return _kernels.POLICY_UCB
    if type(policy) is Random:
        # Its draws depend only on (M, C) and its rng, so they are made ahead of the
        # compiled loop, with the same calls in the same order as the Python one makes.
        return _kernels.POLICY_SCRIPTED
    return None


_FUSION_CODES = {
    "mean": _kernels.FUSE_MEAN,
    "information": _kernels.FUSE_INFORMATION,
    "covariance-intersection": _kernels.FUSE_INTERSECTION,
}


def _run_compiled(
    sc: Scenario,
    truth: TargetHistory,
    history: NodeHistory,
    policy: Any,
    code: int,
    last_event: np.ndarray,
    rng: np.random.Generator,
) -> RawRecord:
    """The fusion center in the compiled kernel; bit-identical to the Python one."""
    cpis = history.update_cpis
    u, m, n_ids = cpis.size, sc.n_nodes, truth.n_targets
    n_sel = sc.n_selected
    cap_tracks = max(u * n_ids, 1)
    cap_peaks = max(history.snap_track.size, 1)
    out = {
        "selected": np.zeros((u, n_sel), dtype=np.intp),
        "available": np.zeros((u, m), dtype=bool),
        "counts": np.zeros((u, 4), dtype=np.intp),
        "track_id": np.zeros(cap_tracks, dtype=np.intp),
        "track_period": np.zeros(cap_tracks, dtype=np.intp),
        "track_age": np.zeros(cap_tracks),
        "track_pos": np.zeros((cap_tracks, 2)),
        "peak_period": np.zeros(cap_peaks, dtype=np.intp),
        "peak_id": np.zeros(cap_peaks, dtype=np.intp),
        "peak_age": np.zeros(cap_peaks),
    }
    age_offset = 1.0 if code == _kernels.POLICY_AOI_GREEDY and policy.age == "incremented" else 0.0
    scripted = np.zeros((u, n_sel), dtype=np.intp)
    if code == _kernels.POLICY_SCRIPTED:
        stub = make_view(t=1, cpi=0, capacity=n_sel, available=np.zeros(m, dtype=bool),
                         track_ids=np.zeros(0, np.intp), ages=np.zeros(0),
                         visibility=np.zeros((m, 0), np.int8), variances=np.zeros((m, 0)),
                         scenario=sc)  # fmt: skip
        for i in range(u):
            scripted[i] = validate_selection(policy.select(stub, rng), stub, "Random")
    ucb_counts, ucb_means = np.zeros(m, dtype=np.intp), np.zeros(m)
    is_ucb = code == _kernels.POLICY_UCB
    n_tracks, n_peaks = _kernels.fusion_center_loop(
        cpis, np.ascontiguousarray(last_event[cpis]), history.snapshot_offsets,
        history.snap_track, history.node, history.target, history.variance, history.snap_pos,
        history.snap_vel, history.snap_cov, n_ids, m, n_sel, sc.flag_hold, code, age_offset,
        sc.alpha, sc.beta, sc.gamma, _FUSION_CODES[sc.fusion], sc.age_unit == "cpi",
        sc.between_updates == "predict", sc.report_variance == "filter", sc.dt,
        *kalman.noise_terms(sc.dt, sc.process_noise), out["selected"], out["available"],
        out["counts"], out["track_id"], out["track_period"], out["track_age"],
        out["track_pos"], out["peak_period"], out["peak_id"], out["peak_age"],
        float(policy.c) if is_ucb else 1.0, is_ucb and policy.reward == "mean", ucb_counts,
        ucb_means, scripted,
    )  # fmt: skip
    if is_ucb:
        policy.counts_, policy.mean_reward_ = ucb_counts, ucb_means
    if code == _kernels.POLICY_ROUND_ROBIN and u:
        policy.next_ = int(out["selected"][-1, -1]) + 1
    return RawRecord(
        cpi=cpis,
        selected=out["selected"],
        available=out["available"],
        counts=out["counts"],
        track_period=out["track_period"][:n_tracks],
        track_id=out["track_id"][:n_tracks],
        track_age=out["track_age"][:n_tracks],
        track_pos=out["track_pos"][:n_tracks],
        peak_period=out["peak_period"][:n_peaks],
        peak_id=out["peak_id"][:n_peaks],
        peak_age=out["peak_age"][:n_peaks],
    )


def _result(
    sc: Scenario,
    truth: TargetHistory,
    history: NodeHistory,
    policy: Any,
    raw: RawRecord,
    last_event: np.ndarray,
    seed: int,
    trace: bool,
) -> RunResult:
    """The RunResult of a run, from what its fusion center recorded."""
    m = sc.n_nodes
    periods, errors, peaks, node_table = build_tables(raw, truth)
    tables = None
    if trace:
        selections = np.zeros((sc.n_cpi, m), dtype=bool)
        rows = np.repeat(raw.cpi, raw.selected.shape[1])
        selections[rows, raw.selected.ravel()] = True
        assert history.trace is not None
        # The flag after CPI n, before any update period at n: selections strictly before n.
        sel_before = np.vstack((np.full((1, m), -1), _last_true(selections)[:-1]))
        flags = (last_event > sel_before) & (
            np.arange(sc.n_cpi)[:, None] - last_event < sc.flag_hold
        )
        tables = {
            "truth": truth.truth_table(),
            **history.trace,
            "flags": pd.DataFrame(
                {
                    "cpi": np.repeat(np.arange(sc.n_cpi), m),
                    "node": np.tile(np.arange(m), sc.n_cpi),
                    "flag": flags.ravel(),
                }
            ),
        }
    return RunResult(
        scenario=sc,
        policy=policy_name(policy),
        seed=seed,
        periods=periods,
        errors=errors,
        peaks=peaks,
        nodes=node_table,
        trace=tables,
    )


def _last_true(events: np.ndarray) -> np.ndarray:
    """(n, M) index of the last True at or before each row, per column; −10¹² if none."""
    idx = np.where(events, np.arange(events.shape[0])[:, None], -(10**12))
    return np.maximum.accumulate(idx, axis=0)
