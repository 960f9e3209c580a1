"""What a selection policy is: the protocol, the FC view it sees, and a conformance check.

A policy is any object with ``select(view, rng) -> node indices``. Learning policies may also
define ``reset()`` (called once before each run) and ``observe(reports)`` (called after each
update period with what the selected nodes reported). A policy sees only what the fusion
center knows, the :class:`View`; never ground truth.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Values of :attr:`View.visibility`.
VISIBLE, UNKNOWN, NOT_VISIBLE = 1, 0, -1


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
) -> View:
    """Build a :class:`View` whose arrays are read-only (the FC's state cannot be edited)."""
    _readonly(available, track_ids, ages, visibility, variances)
    return View(t, cpi, capacity, available, track_ids, ages, visibility, variances, scenario)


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
    )


def check_policy(policy: Policy, *, n_views: int = 20, seed: int = 0) -> None:
    """Conformance check for a selection policy; raises ``AssertionError`` on a violation.

    Checks, on random views of several sizes (no tracks, fewer tracks than nodes, more):
    the answer has ``capacity`` distinct in-range integers; the same learned state and rng
    state give the same answer (checked on a deep copy); the view is not modified;
    ``reset``/``observe``, if present, accept the documented arguments. Run it in your
    own CI, like Gymnasium's ``check_env``.
    """
    name = type(policy).__name__
    assert hasattr(policy, "select"), f"{name} has no select(view, rng) method"
    if hasattr(policy, "reset"):
        policy.reset()
    seeds = np.random.SeedSequence(seed).spawn(n_views)
    for i, ss in enumerate(seeds):
        rng = np.random.default_rng(ss)
        n_nodes = int(rng.integers(1, 12))
        n_tracks = [0, max(n_nodes - 1, 0), 3 * n_nodes][i % 3]
        capacity = int(rng.integers(1, n_nodes + 1))
        view = random_view(rng, n_nodes=n_nodes, n_tracks=n_tracks, capacity=capacity, t=i + 1)
        before = (view.visibility.copy(), view.variances.copy(), view.ages.copy())
        twin_policy = copy.deepcopy(policy)  # same learned state, to check determinism
        # one child for both: each ss.spawn call returns a new, different child
        child = ss.spawn(1)[0]
        state = np.random.default_rng(child)
        twin = np.random.default_rng(child)
        try:
            first = validate_selection(policy.select(view, state), view, name)
        except RuntimeError as exc:
            raise AssertionError(str(exc)) from None
        assert np.array_equal(before[0], view.visibility), f"{name} modified view.visibility"
        assert np.array_equal(before[1], view.variances, equal_nan=True), (
            f"{name} modified view.variances"
        )
        assert np.array_equal(before[2], view.ages), f"{name} modified view.ages"
        assert np.array_equal(
            first, validate_selection(twin_policy.select(view, twin), view, name)
        ), f"{name} is not deterministic given its state and rng"
        if hasattr(policy, "observe"):
            reports = Reports(
                t=view.t,
                selected=first,
                node=first.copy(),
                track_id=np.zeros(first.size, dtype=np.intp),
                variance=np.ones(first.size),
                n_tracks=max(view.n_tracks, 1),
            )
            policy.observe(reports)
