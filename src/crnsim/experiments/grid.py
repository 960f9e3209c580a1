"""The experiment: a grid of scenario points × policies × runs, cut into tasks.

Every run r of a grid has one seed, derived from the root seed through the SeedSequence tree
(``SeedSequence(root, spawn_key=(r,))``), shared by every point and policy: so all of them
face the same targets and measurements (common random numbers), and the policy-independent
network of a run is computed once and reused by every fusion-center configuration of it.
Work is made of *tasks*, one per (network, run) (:func:`make_tasks`); a task's table depends
on the task only. :mod:`crnsim.experiments.runner` runs them.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

import numpy as np

from crnsim import __version__
from crnsim.engine.jit import source_digest
from crnsim.errors import ConfigError
from crnsim.experiments.policy_ids import (  # noqa: F401 - fresh_policy: its old home
    PolicyLike,
    fresh_policy,
    is_object,
    policy_digest,
    policy_key,
    policy_source,
    refuse_duplicates,
    same_policy,
)
from crnsim.limits import MAX_SEED, check_seed
from crnsim.model.base import kind_of
from crnsim.model.sections import resets, slots
from crnsim.policies import label, resolve
from crnsim.scenario import Scenario, read_toml
from crnsim.simulation import check_fits_at, network_key

#: Error thresholds (m) at which per-run ECDFs are stored: 0 to 60 m by 0.25 m.
THRESHOLDS = np.round(np.arange(0.0, 60.0 + 1e-9, 0.25), 2)

#: Summary metrics stored per run.
METRICS = (
    "mean_error",
    "frac_under_5m",
    "mean_age",
    "mean_peak_age",
    "mean_missed",
    "mean_gospa",
    "mean_load",
    "load_sd",
)

#: Per-run series stored per update period t = 1, 2, …
SERIES = ("mean_age", "n_targets", "n_missed")

#: Most simulations (point × policy × run) a grid runs without ``yes=True`` (``--yes``).
MAX_SIMULATIONS = 100_000
#: Most grid points a sweep file may declare (each is validated before any work).
MAX_POINTS = 100_000
#: Most runs per (point, policy).
MAX_RUNS = 10_000_000
#: Most Scenarios a Grid keeps built (about 6 kB each).
SCENARIO_CACHE = 20_000


def run_seed(root: int, run: int) -> int:
    """The seed of run ``run`` of a grid with root seed ``root`` (fits in int64).

    ``crnsim.simulate(scenario, policy, seed=run_seed(root, run))`` reproduces that run.
    """
    child = np.random.SeedSequence(root, spawn_key=(run,))
    return int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@dataclass
class _Built:
    """One point of a Grid, built: its repr when built, its Scenario, what was read of it."""

    shown: str
    scenario: Scenario
    dump: str | None = None
    network: tuple[Any, ...] | None = None


@dataclass(frozen=True)
class Grid:
    """An experiment: points (Scenario overrides) × policies × runs.

    Attributes
    ----------
    base : Scenario
        Fields fixed for the whole grid.
    points : list of dict
        Overrides of ``base``, one per grid point (e.g. ``[{"capacity": 2}, …]``).
    policies : list
        Policy specs (``"aoi"``, ``"aoi:coverage"``, ``"ucb:c=2,reward=mean"``,
        ``"mypkg.policies:Oldest"``), policy objects, policy classes or zero-argument
        factories. Each run gets a fresh policy: a deep copy of an object, a new call of a
        class or factory. In the results each is named by its label
        (:func:`crnsim.policies.label`): a spec by itself, an object by its ``name``, else by
        ``module:Class``; two different policies may not share a label.
    runs : int
        Runs per (point, policy).
    seed : int
        The root seed.
    pairs : list of (int, policy) or None
        If given, only these (point index, policy) combinations are run, instead of the full
        product (the paper's figures are a union of two grids).
    """

    base: Scenario
    points: list[dict[str, Any]]
    policies: list[PolicyLike]
    runs: int
    seed: int = 0
    pairs: list[tuple[int, PolicyLike]] | None = None
    #: Point index → the point's Scenario and what is read of it, each made once, not once
    #: per look-up (a grid looks each point up several times before it runs, and building a
    #: Scenario or its dict costs about a millisecond). At most SCENARIO_CACHE of them.
    _built: dict[int, _Built] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """TypeError naming an argument of the wrong kind (values are checked by validate)."""
        if not isinstance(self.base, Scenario):
            raise TypeError(f"Grid: argument 'base' must be a Scenario, got {_kind_of(self.base)}")
        if not _is_list(self.points) or not all(isinstance(p, dict) for p in self.points):
            raise TypeError(
                "Grid: argument 'points' must be a list of dicts of Scenario fields, got "
                + _kind_of(self.points)
            )
        for point in self.points:
            if not all(isinstance(k, str) for k in point):
                raise TypeError(f"Grid: argument 'points': field names must be strings: {point!r}")
        if not _is_list(self.policies):
            raise TypeError(
                "Grid: argument 'policies' must be a list of policies, got "
                + _kind_of(self.policies)
            )
        if self.pairs is not None and (
            not _is_list(self.pairs)
            or not all(isinstance(p, tuple | list) and len(p) == 2 for p in self.pairs)
        ):
            raise TypeError(
                "Grid: argument 'pairs' must be a list of (point index, policy), got "
                + _kind_of(self.pairs)
            )
        if self.pairs is not None:
            for i, _ in self.pairs:
                if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(self.points):
                    raise ConfigError(f"field 'pairs': point index {i!r} is not a grid point")

    def combos(self) -> list[tuple[int, PolicyLike]]:
        """The (point index, policy) combinations to run, in a fixed order, each once."""
        if self.pairs is not None:
            pairs = list(self.pairs)
        else:
            pairs = [(i, p) for i in range(len(self.points)) for p in self.policies]
        seen: dict[tuple[int, str], PolicyLike] = {}
        for i, policy in pairs:
            seen.setdefault((i, label(policy)), policy)
        return [(i, policy) for (i, _), policy in seen.items()]

    def scenario(self, i: int) -> Scenario:
        """The validated Scenario of point ``i``."""
        return self._point(i).scenario

    def network(self, i: int) -> tuple[Any, ...]:
        """The network of point ``i`` (:func:`crnsim.simulation.network_key`)."""
        built = self._point(i)
        if built.network is None:
            built.network = network_key(built.scenario)
        return built.network

    def _dump(self, i: int) -> str:
        """Point ``i``'s Scenario as sorted JSON: two points are one scenario if equal."""
        built = self._point(i)
        if built.dump is None:
            built.dump = json.dumps(built.scenario.model_dump(), sort_keys=True)
        return built.dump

    def _point(self, i: int) -> _Built:
        point = self.points[i]
        shown, kept = repr(point), self._built.get(i)
        if kept is not None and kept.shown == shown:  # a point changed in place is built anew
            return kept
        built = _Built(shown, self.base.replace(**point))
        if len(self._built) < SCENARIO_CACHE or i in self._built:
            self._built[i] = built
        return built

    @property
    def n_simulations(self) -> int:
        """Simulations of the grid: (point, policy) combinations × runs."""
        return len(self.combos()) * self.runs

    def validate(self, *, yes: bool = False) -> None:
        """Raise ConfigError on a bad point, policy, seed or run count, a label two share, or
        a grid too large.

        A grid of more than MAX_SIMULATIONS simulations is refused with its size unless
        ``yes`` (``--yes``).
        """
        if isinstance(self.runs, bool) or not isinstance(self.runs, int):
            raise ConfigError(f"field 'runs': must be an integer, got {self.runs!r}")
        if not 1 <= self.runs <= MAX_RUNS:
            raise ConfigError(f"field 'runs': must be from 1 to {MAX_RUNS}, got {self.runs}")
        check_seed(self.seed, "field 'seed'")
        if not self.points:
            raise ConfigError("field 'grid': no grid points")
        if len(self.points) > MAX_POINTS:
            raise ConfigError(f"field 'grid': {len(self.points)} points, more than {MAX_POINTS}")
        if self.n_simulations > MAX_SIMULATIONS and not yes:
            raise ConfigError(
                f"the grid has {self.n_simulations} simulations (points × policies × runs), "
                f"more than {MAX_SIMULATIONS}; pass --yes to run it anyway"
            )
        seen_points: dict[str, int] = {}
        for i in range(len(self.points)):
            key = self._dump(i)
            if key in seen_points:
                raise ConfigError(
                    f"field 'grid': points {seen_points[key]} and {i} are the same scenario "
                    f"({self.points[i]!r}); give each once"
                )
            seen_points[key] = i
        pairs = self.pairs if self.pairs is not None else [(0, p) for p in self.policies]
        if not pairs:
            raise ConfigError("field 'policies': no policies")
        by_label: dict[str, PolicyLike] = {}
        keys: dict[str, str] = {}
        for policy in [*self.policies, *(p for _, p in pairs)]:
            name = label(policy)
            if name in by_label:
                other = by_label[name]
                if other is not policy and not same_policy(other, policy):
                    raise ConfigError(
                        f"field 'policies': two different policies share the label {name!r}; "
                        "give each a distinct name attribute"
                    )
                continue
            by_label[name] = policy
            built = resolve(copy.deepcopy(policy) if is_object(policy) else policy)
            keys[name] = policy_key(policy, built)
            if getattr(built, "needs_positions", False):  # every point it runs at
                every = range(len(self.points))
                at = [i for i, p in pairs if label(p) == name] if self.pairs else every
                check_fits_at({i: self.scenario(i) for i in at}, built, name)
        refuse_duplicates(self.policies, keys, "")
        by_point: dict[int, list[PolicyLike]] = {}
        for i, policy in self.pairs or ():
            by_point.setdefault(i, []).append(policy)
        for i, at_point in by_point.items():
            refuse_duplicates(at_point, keys, f" at point {i}")

    def digests(self) -> dict[str, str]:
        """:func:`policy_digest` of each policy that is not a spec string, by label."""
        found = {}
        for _, policy in self.combos():
            digest = policy_digest(policy)
            if digest is not None:
                found[label(policy)] = digest
        return found

    def sources(self) -> dict[str, list[str]]:
        """:func:`policy_source` (file and hash) of each user's policy, by label, and of
        each user's component, by ``family:kind``."""
        found = {}
        for _, policy in self.combos():
            source = policy_source(policy)
            if source is not None:
                found[label(policy)] = list(source)
        for i in range(len(self.points)):
            for name, comp in self.scenario(i).components.items():
                source = policy_source(type(comp))
                if source is not None:
                    found[f"{name}:{kind_of(type(comp))}"] = list(source)
        return found

    def fingerprint(self) -> str:
        """A hash of everything that determines the results (for --resume).

        Policies count by label; objects, classes and factories by their pickled form too
        (:func:`policy_digest`: an object's hyperparameters), and every user's policy by a
        hash of the file of the module that defines it (:meth:`sources`; a user's component
        likewise): results of an
        edited policy are never resumed into. crnsim's own code counts by its version and by
        a hash of its source (:func:`crnsim.engine.jit.source_digest`): results of an edited
        crnsim, even one that keeps the version number, are never resumed into.
        """
        doc = {
            "base": self.base.model_dump(),
            "points": self.points,
            "combos": [(i, label(p)) for i, p in self.combos()],
            "policies": self.digests(),
            "sources": {k: v[1] for k, v in self.sources().items()},
            "seed": self.seed,
            "version": __version__,
            "source": source_digest(),
            "numpy": np.__version__,
        }
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[
            :16
        ]


def _is_list(value: object) -> bool:
    return isinstance(value, list | tuple)


def _kind_of(value: object) -> str:
    shown = repr(value)
    return f"{type(value).__name__} {shown if len(shown) <= 40 else shown[:37] + '...'}"


@dataclass(frozen=True)
class Task:
    """One run seed and every (point, policy) sharing one network.

    ``members`` holds (point index, overrides, label, policy) for each.
    """

    group: int
    run: int
    seed: int
    base: dict[str, Any]
    members: tuple[tuple[int, dict[str, Any], str, PolicyLike], ...]
    keep_errors: bool = False

    @property
    def name(self) -> str:
        return f"g{self.group:03d}-r{self.run:06d}"


class Tasks(Sequence[Task]):
    """The tasks of a grid, made when asked for: run-major, network by network.

    Task ``k`` is run ``k // n_groups`` of network group ``k % n_groups``. Only the groups
    are held (one per network, however many runs), so a grid of ten million runs costs
    its groups' memory, not ten million tasks'. Indexing, slicing, ``len`` and iteration
    work as for a list; two Tasks of equal content compare equal, also to a list.
    """

    def __init__(
        self,
        groups: Sequence[tuple[tuple[int, dict[str, Any], str, PolicyLike], ...]],
        *,
        runs: int,
        seed: int,
        base: dict[str, Any],
    ) -> None:
        self.groups = tuple(groups)
        self.runs = runs
        self.seed = seed
        self.base = base

    def __len__(self) -> int:
        return self.runs * len(self.groups)

    @overload
    def __getitem__(self, k: int) -> Task: ...

    @overload
    def __getitem__(self, k: slice) -> list[Task]: ...

    def __getitem__(self, k: int | slice) -> Task | list[Task]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        n = len(self)
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise TypeError(f"task indices must be integers or slices, not {type(k).__name__}")
        if not -n <= k < n:
            raise IndexError(f"task {k} of {n}")
        run, group = divmod(int(k) % n, len(self.groups))
        return Task(group, run, run_seed(self.seed, run), self.base, self.groups[group])

    def __iter__(self) -> Iterator[Task]:
        for run in range(self.runs):
            seed = run_seed(self.seed, run)
            for group, members in enumerate(self.groups):
                yield Task(group, run, seed, self.base, members)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or len(other) != len(self):
            return False
        return all(a == b for a, b in zip(self, other, strict=True))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Tasks({len(self)} tasks: {self.runs} runs × {len(self.groups)} networks)"


def make_tasks(grid: Grid) -> Tasks:
    """Tasks of a grid, made lazily: combos grouped by their network (fields other than
    ``FC_FIELDS``; :func:`crnsim.simulation.network_key`), one task per (network, run)."""
    groups: dict[tuple[Any, ...], list[tuple[int, dict[str, Any], str, PolicyLike]]] = {}
    for i, policy in grid.combos():
        key = grid.network(i)
        groups.setdefault(key, []).append((i, grid.points[i], label(policy), policy))
    members = [tuple(m) for m in groups.values()]
    return Tasks(members, runs=grid.runs, seed=grid.seed, base=grid.base.model_dump())


SWEEP_KEYS = {"runs", "seed", "policies", "scenario", "grid"}


def load_sweep(path: str | Path) -> Grid:
    """Read a sweep file; raise :class:`ConfigError` naming the file and the bad key.

    The file holds ``runs``, ``seed``, ``policies``, a table ``[scenario]`` of fixed Scenario
    fields and a table ``[grid]`` whose keys are Scenario fields with lists of values; the
    sweep is their product (in the file's order, last key varying fastest).
    """
    doc = read_toml(path)

    def bad(msg: str) -> ConfigError:
        return ConfigError(f"{path}: {msg}")

    unknown = set(doc) - SWEEP_KEYS
    if unknown:
        raise bad(f"unknown key {sorted(unknown)[0]!r} (expected {', '.join(sorted(SWEEP_KEYS))})")
    runs = doc.get("runs", 20)
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise bad(f"field 'runs': must be a positive integer, got {runs!r}")
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise bad(f"field 'seed': must be a non-negative integer, got {seed!r}")
    policies = doc.get("policies", ["aoi"])
    if (
        not isinstance(policies, list)
        or not policies
        or not all(isinstance(p, str) for p in policies)
    ):
        raise bad("field 'policies': must be a non-empty list of policy specs")
    scenario = doc.get("scenario", {})
    grid = doc.get("grid", {})
    for name, table in (("scenario", scenario), ("grid", grid)):
        if not isinstance(table, dict):
            raise bad(f"field {name!r}: must be a table")
    size = 1
    for key, values in grid.items():
        if not isinstance(key, str) or not Scenario.accepts(key):
            raise bad(f"field 'grid.{key}': unknown Scenario field")
        if key in scenario:
            raise bad(f"field 'grid.{key}': also fixed in [scenario]")
        if not isinstance(values, list) or not values:
            raise bad(f"field 'grid.{key}': must be a non-empty list of values")
        kinds = {_kind(v, key) for v in values}
        if len(kinds) > 1:
            raise bad(
                f"field 'grid.{key}': mixed types in one list ({' and '.join(sorted(kinds))})"
            )
        seen: set[str] = set()
        for v in values:  # 2 and 2.0 of a float field are one value
            shown = repr(float(v) if kinds == {"float"} and isinstance(v, int) else v)
            if shown in seen:
                raise bad(f"field 'grid.{key}': value {v!r} given twice; give each once")
            seen.add(shown)
        size *= len(values)
    if size > MAX_POINTS:  # before the product is built
        raise bad(f"field 'grid': {size} points, more than {MAX_POINTS}")
    try:
        base = Scenario.from_mapping(scenario)  # a file's table: a preset, sections, ...
    except ConfigError as exc:
        raise bad(str(exc).replace("field '", "field 'scenario.", 1)) from None
    fixed = {slot: k for k, v in scenario.items() for slot in slots(k, v)}
    for key, values in grid.items():  # no spelling of a [scenario] setting is silently lost
        for value in values:
            for name, option in slots(key, value):
                if (name, option) in fixed:
                    raise bad(
                        f"field 'grid.{key}': also fixed in [scenario] (as {fixed[name, option]!r})"
                    )
                lost = next((k for (f, _), k in fixed.items() if f == name), None)
                if lost is not None and resets(key, value):
                    raise bad(
                        f"field 'grid.{key}': a {name} kind starts the family afresh, so "
                        f"{lost!r}, fixed in [scenario], would be ignored; vary it in [grid] "
                        "or fix the kind in [scenario]"
                    )
    keys = list(grid)
    points: list[dict[str, Any]] = []
    for combo in itertools.product(*grid.values()):
        point = dict(zip(keys, combo, strict=True))
        try:
            sc = base.replace(**point)
        except ConfigError as exc:
            raise bad(str(exc).replace("field '", "field 'grid.", 1)) from None
        points.append({k: sc.get(k) for k in keys})  # 2 of a float field is 2.0
    policy_keys: dict[str, str] = {}
    for spec in policies:
        try:
            policy_keys.setdefault(label(spec), policy_key(spec, resolve(spec)))
        except ConfigError as exc:
            raise bad(f"field 'policies': {exc}") from None
    try:
        refuse_duplicates(policies, policy_keys, "")
    except ConfigError as exc:
        raise bad(str(exc)) from None
    if runs > MAX_RUNS:
        raise bad(f"field 'runs': must be from 1 to {MAX_RUNS}, got {runs}")
    if seed > MAX_SEED:
        raise bad(f"field 'seed': must be an integer from 0 to 2**64 - 1, got {seed}")
    return Grid(base=base, points=points or [{}], policies=list(policies), runs=runs, seed=seed)


def _kind(value: Any, key: str) -> str:
    """The type of a grid value, for the mixed-types check (an int is a float of a float
    field)."""
    if isinstance(value, int) and not isinstance(value, bool):
        info = Scenario.field_info_of(key)
        annotation = info.annotation if info is not None else int
        return "float" if annotation is float else "int"
    return type(value).__name__
