"""What a selection policy is: the protocol, the FC view it sees, and a conformance check.

A policy is any object with ``select(view, rng) -> node indices``. Learning policies may also
define ``reset()`` (called once before each run) and ``observe(reports)`` (called after each
update period with what the selected nodes reported). A policy sees only what the fusion
center knows, the :class:`View`; never ground truth. :class:`BasePolicy` is a base class to
subclass (no-op hooks, a name that is its spec); :func:`check_policy` checks any policy.
"""

from __future__ import annotations

import abc
import copy
import difflib
import inspect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from crnsim.codes import NOT_VISIBLE, UNKNOWN, VISIBLE
from crnsim.errors import ConfigError, PolicyError
from crnsim.policies.registry import registered_name
from crnsim.specs import format_value
from crnsim.specs import signature as cached_signature

if TYPE_CHECKING:
    from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class View:
    """What the fusion center knows at the start of update period ``t``; read-only arrays.

    Attributes
    ----------
    t : int
        Update period number, 1, 2, ...
    cpi : int
        The CPI after which this update period happens.
    capacity : int
        Number of nodes to select, min(C, M).
    available : (M,) bool
        The availability set 𝒜[t]: nodes whose flag A_k is raised.
    track_ids : (J,) int
        Ids of the FC's active tracks, ascending.
    ages : (J,) float
        Δ_j[t − 1] of each active track.
    visibility : (M, J) int8
        The FC's visibility table: ``VISIBLE`` (j ∈ 𝒩_k,FC), ``NOT_VISIBLE`` (j ∈ Ñ_k,FC) or
        ``UNKNOWN`` (node k has never been polled since track j began).
    variances : (M, J) float
        The variance node k last reported for track j (σ_kj by default), NaN unless VISIBLE.
    scenario : Scenario
        The run's configuration (α, β, γ, ...): known to the FC, not ground truth.
    track_variance : (J,) float
        s_j, the per-axis position variance of the FC's fused estimate of track j (half
        the trace of its position covariance), predicted with the constant-velocity model
        to this update period's CPI.
    node_positions : (M, 2) float or None
        Where the nodes are (m); None on a network without positions (the paper's).
    track_positions : (J, 2) float or None
        The FC's estimate of each active track's position (m), as it holds it (held or
        predicted, by ``between_updates``); None in a hand-made view that gives none.
    """

    t: int
    cpi: int
    capacity: int
    available: BoolArray
    track_ids: IntArray
    ages: FloatArray
    visibility: npt.NDArray[np.int8]
    variances: FloatArray
    scenario: Scenario
    track_variance: FloatArray
    node_positions: FloatArray | None = None
    track_positions: FloatArray | None = None

    @property
    def n_nodes(self) -> int:
        """M, the number of nodes."""
        return int(self.available.shape[0])

    @property
    def n_tracks(self) -> int:
        """J, the number of active FC tracks."""
        return int(self.track_ids.shape[0])


@dataclass(frozen=True, eq=False)
class Reports:
    """What the selected nodes reported in update period ``t``, after fusion.

    Attributes
    ----------
    t : int
        Update period number.
    selected : (C,) int
        The selected nodes K[t], in the order the policy returned them.
    node : (R,) int
        Reporting node of each report row.
    track_id : (R,) int
        Track id of each report row.
    variance : (R,) float
        The reported variance of each row (σ_kj by default).
    n_tracks : int
        Number of active FC tracks after this update period's fusion and retirement.
    """

    t: int
    selected: IntArray
    node: IntArray
    track_id: IntArray
    variance: FloatArray
    n_tracks: int


@runtime_checkable
class Policy(Protocol):
    """A node-selection policy: one required method."""

    def select(self, view: View, rng: np.random.Generator) -> npt.ArrayLike:
        """Return ``view.capacity`` distinct node indices in ``[0, view.n_nodes)``."""
        ...


def validate_selection(selected: npt.ArrayLike, view: View, name: str = "policy") -> IntArray:
    """Check a policy's answer and return it as an int array; raise ``RuntimeError`` if bad."""
    arr = np.asarray(selected)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise RuntimeError(f"{name}.select must return a 1-D array of integers, got {arr!r}")
    arr = arr.astype(np.intp, copy=False)
    if arr.size != view.capacity:
        raise RuntimeError(
            f"{name}.select returned {arr.size} nodes, expected capacity {view.capacity}"
        )
    if arr.size and (arr.min() < 0 or arr.max() >= view.n_nodes):
        raise RuntimeError(f"{name}.select returned a node outside [0, {view.n_nodes})")
    if arr.size and np.bincount(arr, minlength=view.n_nodes).max() > 1:
        raise RuntimeError(f"{name}.select returned repeated nodes: {arr.tolist()}")
    return arr


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


def make_view(
    *,
    t: int,
    cpi: int,
    capacity: int,
    available: BoolArray,
    track_ids: IntArray,
    ages: FloatArray,
    visibility: npt.NDArray[np.int8],
    variances: FloatArray,
    scenario: Scenario,
    track_variance: FloatArray | None = None,
    node_positions: FloatArray | None = None,
    track_positions: FloatArray | None = None,
) -> View:
    """Build a :class:`View` whose arrays are read-only (the FC's state cannot be edited).

    ``track_variance`` defaults to ones (for hand-made views); the positions to None.
    """
    s = np.ones(track_ids.shape[0]) if track_variance is None else track_variance
    _readonly(available, track_ids, ages, visibility, variances, s)
    nodes, tracks = (None if a is None else np.array(a, dtype=np.float64)
                     for a in (node_positions, track_positions))  # fmt: skip
    _readonly(*(a for a in (nodes, tracks) if a is not None))
    return View(
        t, cpi, capacity, available, track_ids, ages, visibility, variances, scenario, s,
        nodes, tracks,
    )  # fmt: skip


def random_view(
    rng: np.random.Generator,
    *,
    n_nodes: int = 6,
    n_tracks: int = 8,
    capacity: int = 3,
    t: int = 1,
    scenario: Scenario | None = None,
) -> View:
    """A random but self-consistent View, for tests and :func:`check_policy`."""
    from crnsim.scenario import Scenario

    vis = rng.choice(np.array([NOT_VISIBLE, UNKNOWN, VISIBLE], dtype=np.int8), (n_nodes, n_tracks))
    var = np.where(vis == VISIBLE, 1.0 / rng.gamma(2.0, 1.0, (n_nodes, n_tracks)), np.nan)
    sc = scenario or Scenario(n_nodes=n_nodes, capacity=max(capacity, 1))
    return make_view(
        t=t,
        cpi=4 * t,
        capacity=min(capacity, n_nodes),
        available=rng.random(n_nodes) < 0.5,
        track_ids=np.sort(rng.choice(10 * n_tracks + 10, n_tracks, replace=False)).astype(np.intp),
        ages=rng.integers(1, 10, n_tracks).astype(np.float64),
        visibility=vis,
        variances=var,
        scenario=sc,
        track_variance=rng.uniform(0.1, 30.0, n_tracks),
    )


#: The methods the engine calls on a policy; ``select`` is the only required one.
HOOKS = ("select", "reset", "observe")


class BasePolicy(abc.ABC):
    """A base class for selection policies: no-op hooks and a name that is the policy's spec.

    Subclasses implement :meth:`select`, and :meth:`reset`/:meth:`observe` if they learn.
    As in scikit-learn, the constructor only stores its keyword arguments (its
    hyperparameters) under their own names; :meth:`validate` checks them, once, when the
    policy is built from a spec; learned state lives in attributes with a trailing underscore,
    set by :meth:`reset`.
    """

    @abc.abstractmethod
    def select(self, view: View, rng: np.random.Generator) -> npt.ArrayLike:
        """Return ``view.capacity`` distinct node indices in ``[0, view.n_nodes)``."""

    def reset(self) -> None:  # noqa: B027 - a hook that may stay a no-op
        """Forget what was learned; called once before each run. Does nothing here."""

    def observe(self, reports: Reports) -> None:  # noqa: B027 - a hook that may stay a no-op
        """Learn from an update period's reports. Does nothing here."""

    def validate(self) -> None:  # noqa: B027 - a hook that may stay a no-op
        """Raise :class:`~crnsim.errors.ConfigError` naming a bad hyperparameter."""

    @classmethod
    def _parameters(cls) -> list[inspect.Parameter]:
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        params = cached_signature(cls.__init__).parameters.values()
        return [p for p in params if p.name != "self" and p.kind in kinds]

    def get_params(self) -> dict[str, Any]:
        """The hyperparameters: the constructor's arguments, read back from the attributes."""
        return {p.name: getattr(self, p.name) for p in self._parameters() if hasattr(self, p.name)}

    @property
    def name(self) -> str:
        """The spec that rebuilds this policy: its registered name (else ``module:Class``),
        then the hyperparameters that differ from their defaults, e.g. ``ucb:c=2,reward=mean``.

        Results (``RunResult.policy``, the ``policy`` column of a grid) name the policy so.
        Override it with a class attribute ``name = "..."`` if you prefer another label.
        """
        cls = type(self)
        head = registered_name(cls) or f"{cls.__module__}:{cls.__qualname__}"
        changed = []
        for p in self._parameters():
            if not hasattr(self, p.name):
                continue
            value = getattr(self, p.name)
            if p.default is not p.empty and _same(value, p.default):
                continue
            changed.append(f"{p.name}={format_value(value)}")
        return f"{head}:{','.join(changed)}" if changed else head


class KernelPolicy(BasePolicy):
    """A base class for policies that run only as compiled kernels, with no
    ``select(view, rng)``: a user's numba policy, the distributed policies (the nodes decide,
    from node-side information no View carries) and the oracle (it needs the truth).

    Subclasses define ``kernels(setting)`` (:mod:`crnsim.policies.compiled`).
    """

    select = None  # type: ignore[assignment]  # no View-based selection


def active_hook(policy: object, hook: str) -> Any:
    """``policy``'s bound ``reset`` or ``observe``, or None if it has none or only inherits
    :class:`BasePolicy`'s no-op (so an engine need not build reports nobody reads)."""
    method = getattr(policy, hook, None)
    if method is None or getattr(type(policy), hook, None) is getattr(BasePolicy, hook):
        return None
    return method


def _same(a: object, b: object) -> bool:
    """Whether a hyperparameter equals its default (``True`` is not ``1`` here)."""
    if isinstance(a, bool) != isinstance(b, bool):
        return False
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # e.g. an array compared with a default
        return False


def misspelled_hooks(policy: object) -> list[tuple[str, str]]:
    """Public methods of ``policy`` whose names look like a hook but are not one.

    Returns (method, hook) pairs, e.g. ``[("observ", "observe")]``: the engine calls only
    ``select``, ``reset`` and ``observe``, so a misspelled hook would silently never run
    (a :class:`BasePolicy` subclass even has a no-op ``observe`` to call instead). Other
    public methods (helpers such as ``UCB.index``) are fine.
    """
    found = []
    cls = type(policy)
    for attr in dir(cls):
        if attr.startswith("_") or attr in HOOKS or not callable(getattr(cls, attr, None)):
            continue
        close = difflib.get_close_matches(attr.lower(), HOOKS, n=1, cutoff=0.75)
        if close:
            found.append((attr, close[0]))
    return found


#: Consecutive update periods per episode of :func:`check_policy` (one network, one run).
EPISODE = 4


def _takes(method: Any, n_args: int) -> bool:
    try:
        inspect.signature(method).bind(*([None] * n_args))
    except TypeError:
        return False
    except ValueError:  # no signature to read (a builtin): assume it does
        return True
    return True


def reports_for(view: View, selected: IntArray) -> Reports:
    """Reports consistent with ``view``: each selected node reports its VISIBLE tracks."""
    visible = view.visibility == VISIBLE
    rows = [(k, j) for k in selected.tolist() for j in np.flatnonzero(visible[k])]
    node = np.array([k for k, _ in rows], dtype=np.intp)
    track = np.array([j for _, j in rows], dtype=np.intp)
    reports = Reports(
        t=view.t,
        selected=selected.copy(),
        node=node,
        track_id=view.track_ids[track].astype(np.intp),
        variance=view.variances[node, track].astype(np.float64),
        n_tracks=view.n_tracks,
    )
    _readonly(reports.selected, reports.node, reports.track_id, reports.variance)
    return reports


def check_policy(policy: object, *, n_views: int = 20, seed: int = 0) -> None:
    """Conformance check for a selection policy; raises :class:`PolicyError` on a violation.

    Run it in your own CI, like Gymnasium's ``check_env``. It checks that

    * ``select(view, rng)`` exists, and ``reset()`` and ``observe(reports)``, if present,
      take those arguments; no public method is a misspelled hook (``observ``, ``rest``,
      ``Select``: the engine would never call it);
    * on ``n_views`` random views, in runs of :data:`EPISODE` consecutive update periods on
      one network (sizes vary: no tracks, fewer tracks than nodes, more), each answer is
      ``capacity`` distinct node indices in range; the view is not modified; a deep copy of
      the policy, given the same rng state, answers the same (everything it learned is in
      the object); after each answer, ``observe`` gets consistent reports and must not
      change the array ``select`` returned;
    * if it has ``reset``, each run starts with it, and a run replayed after ``reset()``
      gives the same answers (it forgets what it learned);
    * a policy with compiled kernels (``kernels(setting)``, :mod:`crnsim.policies.compiled`;
      ``select`` is then optional) runs in the engine on networks of
      :data:`KERNEL_NETWORKS` nodes, every selection checked there; the same seed gives the
      same run; and if it also has ``select``, both drivers select the same nodes.

    The checks raise explicitly (no ``assert``), so they also run under ``python -O``.
    """
    name = type(policy).__name__
    select = getattr(policy, "select", None)
    compiled = callable(getattr(policy, "kernels", None))
    if not callable(select) and not compiled:
        raise PolicyError(f"{name} has no select(view, rng) method and no kernels(setting)")
    for attr, hook in misspelled_hooks(policy):
        raise PolicyError(
            f"{name}.{attr} looks like a misspelled {hook!r}: the engine calls only "
            f"{', '.join(HOOKS)}, so it would never run"
        )
    if callable(select):
        _check_select(policy, name, n_views, seed)
    if compiled:
        _check_kernels(policy, name, seed)


def _check_select(policy: Any, name: str, n_views: int, seed: int) -> None:
    """check_policy's checks of ``select(view, rng)`` on random views."""
    for hook, n_args, signature in (
        ("select", 2, "select(view, rng)"),
        ("reset", 0, "reset()"),
        ("observe", 1, "observe(reports)"),
    ):
        method = getattr(policy, hook, None)
        if method is not None and not (callable(method) and _takes(method, n_args)):
            raise PolicyError(f"{name}.{hook} must be a method {signature}")
    reset = getattr(policy, "reset", None)
    seeds = np.random.SeedSequence(seed).spawn(max(1, -(-n_views // EPISODE)))
    for e, ss in enumerate(seeds):
        rng = np.random.default_rng(ss)
        n_nodes = int(rng.integers(1, 12))
        capacity = int(rng.integers(1, n_nodes + 1))
        views = [
            random_view(
                rng,
                n_nodes=n_nodes,
                n_tracks=[0, max(n_nodes - 1, 0), 3 * n_nodes][(e + t) % 3],
                capacity=capacity,
                t=t + 1,
            )
            for t in range(EPISODE)
        ]
        streams = ss.spawn(EPISODE)  # one rng state per update period, shared with the twin
        if reset is not None:
            reset()
        first = _episode(policy, name, views, streams)
        if reset is not None:
            reset()
            again = _episode(policy, name, views, streams)
            for t, (a, b) in enumerate(zip(first, again, strict=True), start=1):
                if not np.array_equal(a, b):
                    raise PolicyError(
                        f"{name} answered {b.tolist()} in update period {t} after reset(), "
                        f"{a.tolist()} before: reset() must forget what it learned"
                    )


#: The engine, as check_policy runs compiled kernels in it: ``crnsim.simulation`` registers
#: its ``simulate`` here when it is imported (the policies sit below the engine, so they
#: cannot import it).
ENGINE: dict[str, Any] = {}

#: The networks (M, C) on which check_policy runs a compiled policy in the engine.
KERNEL_NETWORKS = ((1, 1), (4, 2), (7, 7), (3, 5))


def _check_kernels(policy: Any, name: str, seed: int) -> None:
    """check_policy's checks of compiled kernels: runs in the engine on small networks,
    each selection checked by the engine; the same seed gives the same run; a policy that
    also has ``select(view, rng)`` selects the same nodes through both drivers."""
    from crnsim.policies.compiled import python_twin, runs_compiled
    from crnsim.scenario import Scenario

    simulate = ENGINE.get("simulate")
    if simulate is None:  # crnsim/__init__ imports the engine, which registers it
        raise RuntimeError("check_policy needs the engine: import crnsim first")
    both = callable(getattr(policy, "select", None)) and runs_compiled(policy)
    for m, c in KERNEL_NETWORKS:
        sc = Scenario(n_nodes=m, capacity=c, n_cpi=120)
        mine = copy.deepcopy(policy)
        runs = [mine, mine, copy.deepcopy(policy)]  # the same object twice: a fresh state
        if both:
            runs.append(python_twin(policy))
        got = []
        for run in runs:
            try:
                got.append(simulate(sc, run, seed=seed).periods["selected"].tolist())
            except (RuntimeError, ConfigError) as exc:
                raise PolicyError(f"{name} (M={m}, C={c}): {exc}") from None
        if got[0] != got[2]:
            raise PolicyError(f"{name}'s compiled kernels are not deterministic given the seed")
        if got[0] != got[1]:
            raise PolicyError(
                f"{name} ran differently the second time on the same object: kernels(setting)"
                " must return a fresh state for each run (not one kept on the policy)"
            )
        if both:
            pairs = enumerate(zip(got[0], got[3], strict=True), 1)  # the same periods
            t = next((t for t, (a, b) in pairs if a != b), None)
            if t is not None:
                raise PolicyError(
                    f"{name}'s kernels and its select(view, rng) disagree (M={m}, C={c}, update"
                    f" period {t}): {got[0][t - 1]} compiled, {got[3][t - 1]} from select"
                )


def _episode(
    policy: Any, name: str, views: list[View], streams: list[np.random.SeedSequence]
) -> list[IntArray]:
    """One run of consecutive update periods: select, check, observe; the answers."""
    observe = getattr(policy, "observe", None)
    answers = []
    for view, stream in zip(views, streams, strict=True):
        before: list[np.ndarray] = [view.visibility.copy(), view.variances.copy(), view.ages.copy()]
        twin = copy.deepcopy(policy)  # the same learned state, to check determinism
        raw: Any = policy.select(view, np.random.default_rng(stream))
        got = _checked(raw, view, name)
        kept = got.copy()
        for field, old in zip(("visibility", "variances", "ages"), before, strict=True):
            if not np.array_equal(old, getattr(view, field), equal_nan=True):
                raise PolicyError(f"{name} modified view.{field}")
        other = _checked(twin.select(view, np.random.default_rng(stream)), view, name)
        if not np.array_equal(got, other):
            raise PolicyError(
                f"{name} is not deterministic given its state and rng: {got.tolist()}, then "
                f"{other.tolist()} from a deep copy (keep all learned state in the object)"
            )
        if observe is not None:
            observe(reports_for(view, kept))
            if not np.array_equal(np.asarray(raw), kept):
                raise PolicyError(
                    f"{name}.observe changed the array select returned: return a copy, not "
                    "the policy's own state"
                )
        answers.append(kept)
    return answers


def _checked(raw: Any, view: View, name: str) -> IntArray:
    try:
        return validate_selection(raw, view, name).copy()
    except RuntimeError as exc:
        raise PolicyError(str(exc)) from None
