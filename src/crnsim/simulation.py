"""One run of the network: scene, nodes and fusion center, CPI by CPI.

Four independent random streams come from one seed through ``SeedSequence.spawn``: the
scene (births, motion, turns, retirements, visibility, variances), the update schedule, the
nodes' measurement noise and the policy. None of the first three depends on the policy or
the capacity, so for one seed every policy faces the same targets and the same measurements
(common random numbers).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from crnsim.engine.loop import FCRun
from crnsim.errors import ConfigError, raise_user_error
from crnsim.limits import check_memory, check_seed
from crnsim.metrics import RawRecord, build_tables, error_ecdf, raw_record, summarize
from crnsim.node_history import NodeHistory, simulate_nodes
from crnsim.nodes import NodeBlock, NodeStage, NodeTracks
from crnsim.policies import Full, Policy, label, resolve
from crnsim.policies.base import ENGINE
from crnsim.presets import SUITE
from crnsim.scenario import Scenario
from crnsim.targets import TargetHistory, simulate_targets

#: Names of the independent random streams, in the order they are spawned from the seed.
STREAMS = ("scene", "schedule", "noise", "policy")


def stream_seeds(seed: int | np.random.SeedSequence) -> dict[str, np.random.SeedSequence]:
    """The seeds of the run's independent streams, spawned from one seed."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return dict(zip(STREAMS, ss.spawn(len(STREAMS)), strict=True))


def streams(seed: int | np.random.SeedSequence) -> dict[str, np.random.Generator]:
    """The run's independent generators, spawned from one seed."""
    return {name: np.random.default_rng(s) for name, s in stream_seeds(seed).items()}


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
        ``error`` (m), ``age``, and the FC's position estimate ``x``, ``y`` (m).
    peaks : DataFrame
        One row per age reset: ``t``, ``track_id``, ``peak_age`` (the age just before).
    nodes : DataFrame
        Per node: ``node``, ``times_selected``, ``times_available``, ``frac_selected``,
        ``frac_available``.
    trace : dict of DataFrame or None
        With ``trace=True``: per-CPI ``truth``, ``measurements``, ``node_tracks``, ``flags``;
        and ``layout`` (``node``, ``x``, ``y``: the nodes' positions) when they have any.
    tracks : DataFrame
        One row per (update period, FC track), every active track: ``t``, ``track_id``,
        ``false`` (its target is dead: a false track to GOSPA), ``error`` (m; NaN when
        false), ``age``, ``x``, ``y`` (m). GOSPA per period is a function of these rows and
        the truth (``trace["truth"]``) alone.
    """

    scenario: Scenario
    policy: str
    seed: int
    periods: pd.DataFrame
    errors: pd.DataFrame
    peaks: pd.DataFrame
    nodes: pd.DataFrame
    trace: dict[str, pd.DataFrame] | None = None
    tracks: pd.DataFrame = field(default_factory=pd.DataFrame)
    _summary: dict[str, float] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, float]:
        """mean_error, frac_under_5m, mean_age, mean_peak_age, mean_missed, mean_gospa,
        mean_load and load_sd (|K[t]|: C, except for the distributed policies)."""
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
    scenario: Scenario | str | Mapping[str, Any] | None = None,
    policy: str | Policy = "aoi",
    seed: int = 0,
    trace: bool = False,
    engine: str | None = None,
) -> RunResult:
    """Simulate one run of the network.

    Parameters
    ----------
    scenario
        The configuration: a Scenario, the name of a preset (``"paper"``, ``"tight"``, ...:
        the scenarios of ``crnsim compare``) or a mapping of Scenario fields; defaults to
        ``Scenario()`` (the paper's Table I). Anything else is a TypeError.
    policy
        A policy spec (``"aoi"``, ``"ucb:c=2"``, ``"mymodule:MyPolicy"``, ...) or an object
        with ``select(view, rng)``. ``reset()`` is called on it first, if present.
    seed
        Fixes the run bit for bit: an integer from 0 to 2**64 − 1 (None is refused).
    trace
        Also keep per-CPI tables of truth, measurements, node tracks and flags.
    engine
        Deprecated, and ignored: ``"auto"``, ``"numba"`` or ``"numpy"`` all run the one
        compiled engine (crnsim has a single implementation of each step). Giving it warns
        (DeprecationWarning); it goes in crnsim 0.3.
    """
    check_engine(engine)
    seed = check_seed(seed)  # before any work: an int in [0, 2**64 - 1], never None
    sc = as_scenario(scenario)
    check_memory(sc, trace=trace)
    return simulate_group([sc], [policy], seed, trace=trace)[0]


def as_scenario(value: Any, name: str = "scenario") -> Scenario:
    """``value`` as a validated Scenario: a Scenario, None (the paper's), the name of a
    scenario of ``crnsim compare``'s suite (``"paper"``, ``"tight"``, ...) or a mapping of
    Scenario fields.

    Raises
    ------
    TypeError
        Anything else, naming the argument.
    ConfigError
        An unknown preset name or a bad field.
    """
    if value is None:
        return Scenario()
    if isinstance(value, Scenario):
        return value
    if isinstance(value, str):
        key = value.strip().lower()
        if key not in SUITE:
            raise ConfigError(f"{name}: unknown preset {value!r} (choose from {', '.join(SUITE)})")
        return SUITE[key].scenario()
    if isinstance(value, Mapping):
        bad = [k for k in value if not isinstance(k, str)]
        if bad:
            raise TypeError(f"argument {name!r}: field names must be strings, got {bad[0]!r}")
        return Scenario(**value)
    raise TypeError(
        f"argument {name!r} must be a crnsim.Scenario, a preset name or a mapping of Scenario "
        f"fields, got {type(value).__name__}"
    )


#: Accepted values of the deprecated ``engine`` (all run the same engine).
ENGINES = ("auto", "numpy", "numba")


#: What giving ``engine`` (``--engine``) says: it is deprecated.
ENGINE_DEPRECATED = (
    "engine is deprecated and does nothing: there is one compiled engine; it goes in crnsim 0.3"
)


def check_engine(engine: str | None) -> None:
    """Raise ConfigError for an unknown ``engine`` name; warn (DeprecationWarning) for any
    name given, since every one runs the same engine. None, the default, says nothing."""
    if engine is None:
        return
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
    import warnings

    warnings.warn(ENGINE_DEPRECATED, DeprecationWarning, stacklevel=3)


def check_fits(scenario: Scenario, policy: Any, name: str | None = None) -> None:
    """Raise ConfigError if the policy object needs what the scenario lacks: node positions
    (``needs_positions``, e.g. ``aoi:weight=range``) on a network without a layout."""
    if getattr(policy, "needs_positions", False) and not scenario.components.layout.has_positions:
        raise ConfigError(
            f"policy {name or label(policy)!r} needs node positions: set layout.kind to "
            "'uniform' or 'fixed'"
        )
    if getattr(policy, "distributed", False) and scenario.components.capacity.kind != "fixed":
        raise ConfigError(
            f"policy {name or label(policy)!r} is distributed: its nodes push at a budget of "
            "their own, which takes a fixed capacity in this version (capacity.kind = "
            "'fixed')"
        )


def check_fits_at(points: Mapping[int, Scenario], policy: Any, name: str) -> None:
    """:func:`check_fits` at each grid point, the error naming the point."""
    for i, sc in points.items():
        try:
            check_fits(sc, policy, name)
        except ConfigError as exc:
            raise ConfigError(f"grid point {i}: {exc}") from None


def prepare(scenario: Scenario, policy: Any) -> tuple[Scenario, Any]:
    """The policy object for ``policy``, and the scenario it runs with (C = M for ``full``).

    ``policy`` is anything :func:`crnsim.policies.resolve` takes: a spec string
    (``"ucb:c=2"``, ``"mymod:MyPolicy"``), a policy object, a class or a factory.
    """
    pol: Any = resolve(policy)
    check_fits(scenario, pol, label(policy))
    if isinstance(pol, Full):  # every node, whatever the capacity's kind
        scenario = scenario.replace(capacity=f"fixed:c={scenario.n_nodes}")
    return scenario, pol


#: Scenario fields that only the fusion center, the policy and the metrics read, with the
#: component families of the FC (:data:`FC_FAMILIES`); every other field shapes the
#: policy-independent network (truth, schedule, nodes).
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
        "gospa_cutoff",
        "gospa_order",
    }
)


#: The component families only the fusion center reads (their dotted keys are FC fields).
FC_FAMILIES = frozenset({"fusion", "capacity", "channel"})


def network_key(scenario: Scenario) -> tuple[Any, ...]:
    """What determines a scenario's network: every field but :data:`FC_FIELDS` and the
    dotted keys of :data:`FC_FAMILIES`."""
    return tuple(
        sorted(
            (k, repr(v))
            for k, v in scenario.to_dict().items()
            if k not in FC_FIELDS and k.partition(".")[0] not in FC_FAMILIES
        )
    )


def simulate_group(
    scenarios: list[Scenario],
    policies: list[Any],
    seed: int,
    *,
    trace: bool = False,
    block_cpis: int | None = None,
) -> list[RunResult]:
    """Runs of one seed that share one network: member i is ``(scenarios[i], policies[i])``.

    The scenarios may differ only in :data:`FC_FIELDS`. The network (truth, update times,
    node filters) is computed once, block by block, and every member's fusion center
    consumes each block as it comes: each result equals ``simulate(scenarios[i],
    policies[i], seed)``, at the cost of one node stage for the whole group.
    """
    if len(scenarios) != len(policies) or not scenarios:
        raise ValueError("simulate_group needs one policy per scenario, and at least one")
    prepared = [prepare(sc, pol) for sc, pol in zip(scenarios, policies, strict=True)]
    key = network_key(prepared[0][0])
    if any(network_key(sc) != key for sc, _ in prepared[1:]):
        raise ValueError("simulate_group: the scenarios differ in more than FC_FIELDS")
    sc0 = prepared[0][0]
    seeds = stream_seeds(seed)
    rng = {name: np.random.default_rng(s) for name, s in seeds.items()}
    truth = simulate_targets(sc0, rng["scene"])
    is_update = rng["schedule"].random(sc0.n_cpi) < sc0.update_prob
    stage = NodeStage(sc0, truth, is_update, rng["noise"], block_cpis=block_cpis, trace=trace)
    n_periods = int(stage.update_cpis.size)
    runs = []
    for sc, pol in prepared:
        reset(pol)
        # Each member its own copy of the policy stream's seed: Generator.spawn advances
        # its SeedSequence, which members must not share.
        policy_rng = np.random.default_rng(copy.deepcopy(seeds["policy"]))
        runs.append(
            FCRun(
                sc,
                pol,
                policy_rng,
                stage.tracks,
                truth.n_targets,
                n_periods,
                truth=truth,
                nodes=truth.nodes,
            )
        )
    blocks: list[NodeBlock] = []
    for block in stage:
        for run in runs:
            run.advance(block)
        if trace:
            blocks.append(block)
    history = None
    if trace:
        history = _joined(stage.tracks, blocks, sc0.n_nodes)
    return [
        _result(
            run.scenario,
            truth,
            stage.update_cpis,
            given if isinstance(given, str) else run.policy,  # a spec names its results
            raw_record(stage.update_cpis, run.finish()),
            seed,
            history,
        )
        for run, given in zip(runs, policies, strict=True)
    ]


def reset(policy: Any) -> None:
    """Call ``policy.reset()`` if it has one; an error of a user's is named
    (:class:`~crnsim.errors.UserCodeError`)."""
    if hasattr(policy, "reset"):
        try:
            policy.reset()
        except BaseException as exc:
            raise_user_error(exc, policy, "reset")


def _joined(tracks: NodeTracks, blocks: list[NodeBlock], n_nodes: int) -> NodeHistory:
    from crnsim.node_history import join_blocks

    return join_blocks(tracks, blocks, n_nodes)


def simulate_network(
    scenario: Scenario,
    rng: dict[str, np.random.Generator],
    *,
    trace: bool = False,
    engine: str | None = None,
    block_cpis: int | None = None,
) -> tuple[TargetHistory, NodeHistory]:
    """The policy-independent part of a run, whole: ground truth, update schedule and nodes.

    For tests, benchmarks and the literal reference; a run itself consumes the node stage
    block by block (:func:`simulate_group`) and never holds all of it.
    """
    check_engine(engine)
    truth = simulate_targets(scenario, rng["scene"])
    is_update = rng["schedule"].random(scenario.n_cpi) < scenario.update_prob
    history = simulate_nodes(
        scenario, truth, is_update, rng["noise"], trace=trace, block_cpis=block_cpis
    )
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
    engine: str | None = None,
) -> RunResult:
    """Run the fusion center and the policy over a whole, precomputed network history."""
    check_engine(engine)
    sc = scenario
    reset(policy)
    tracks = NodeTracks(
        history.node,
        history.target,
        history.variance,
        history.started,
        history.last_measured,
        history.retired,
        history.visit_offsets,
        history.visit_start,
        history.visit_end,
    )
    block = NodeBlock(
        first_cpi=0,
        end_cpi=sc.n_cpi,
        first_period=0,
        update_cpis=history.update_cpis,
        last_event=history.last_event,
        snapshot_offsets=history.snapshot_offsets,
        snap_track=history.snap_track,
        snap_state=np.ascontiguousarray(np.column_stack((history.snap_pos, history.snap_vel))),
        snap_cov=history.snap_cov,
        snap_var=history.snap_var,
        interesting=history.interesting,
    )
    run = FCRun(
        sc, policy, rng, tracks, truth.n_targets, int(history.update_cpis.size), truth=truth,
        nodes=truth.nodes,
    )  # fmt: skip
    run.advance(block)
    raw = raw_record(history.update_cpis, run.finish())
    return _result(sc, truth, history.update_cpis, policy, raw, seed, history if trace else None)


def _result(
    sc: Scenario,
    truth: TargetHistory,
    update_cpis: np.ndarray,
    policy: Any,
    raw: RawRecord,
    seed: int,
    history: NodeHistory | None,
) -> RunResult:
    """The RunResult of a run, from what its fusion center recorded."""
    m = sc.n_nodes
    periods, errors, peaks, node_table, track_table = build_tables(raw, truth, sc)
    tables = None
    if history is not None:
        assert history.trace is not None
        last_event = _last_true(history.interesting)
        selections = np.zeros((sc.n_cpi, m), dtype=bool)
        rows = np.repeat(raw.cpi, raw.selected.shape[1])
        picked = raw.selected.ravel()
        selections[rows[picked >= 0], picked[picked >= 0]] = True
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
        if truth.nodes is not None:
            tables["layout"] = pd.DataFrame(
                {"node": np.arange(m), "x": truth.nodes[:, 0], "y": truth.nodes[:, 1]}
            )
    return RunResult(
        scenario=sc,
        policy=policy_name(policy),
        seed=seed,
        periods=periods,
        errors=errors,
        peaks=peaks,
        nodes=node_table,
        trace=tables,
        tracks=track_table,
    )


def _last_true(events: np.ndarray) -> np.ndarray:
    """(n, M) index of the last True at or before each row, per column; −10¹² if none."""
    idx = np.where(events, np.arange(events.shape[0])[:, None], -(10**12))
    return np.maximum.accumulate(idx, axis=0)


ENGINE["simulate"] = simulate  # for check_policy's runs of compiled kernels
