"""Ground truth: births, motion, turns and retirements of targets, for a whole run at once.

Targets do not react to the radar network, so their history is generated for the whole run
at once: the random draws vectorized, the motion in one compiled pass over the rows. The
per-CPI laws are those of docs/model.md: in each CPI every live target (1) moves, (2) with
probability p_t draws a new velocity, (3) with probability p_r retires; then Poisson(p_s)
targets are born.

Storage is target-major: the rows of target j, one per CPI in which it is live, are
``rows_start[j] … rows_start[j] + n_rows[j] − 1``, for CPIs ``first[j] … last[j]``.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from crnsim.coverage import Coverage, dynamic_coverage, static_coverage
from crnsim.engine.jit import njit
from crnsim.errors import UserCodeError, qualified_name, raise_user_error
from crnsim.journal_targets import simulate_journal
from crnsim.model import family
from crnsim.model.base import own_stream
from crnsim.model.layout import check_positions
from crnsim.model.sections import region_of
from crnsim.model.targets import JournalTargets
from crnsim.scenario import Scenario

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: The arrays of a :class:`TargetHistory` that compiled code reads, passed as one argument.
Truth = namedtuple("Truth", "first last rows_start position")


@dataclass(frozen=True, eq=False)
class TargetHistory:
    """The ground truth of one run.

    A target is *live* in CPI n when it exists after that CPI's scene step (it was born in
    or before n and has not retired in or before n); the nodes measure exactly the live
    targets. Target ids are ``0 … n_targets − 1`` and are never reused.

    Attributes
    ----------
    n_cpi : int
        Number of CPIs.
    born : (N,) int
        CPI of birth; −1 for targets of the initial scene.
    first, last : (N,) int
        First and last CPI in which the target is live (``last < first`` if it retired in
        CPI 0 before ever being seen).
    retired : (N,) int
        CPI in which it retired (``last + 1``); ``n_cpi`` if it outlived the run.
    visible : (N, M) bool
        Whether node k can see target j, for its whole life (the sensing component's
        :meth:`~crnsim.model.sensing.Sensing.visible`; the paper's: probability p_o); for a
        dynamic sensing kind, whether it ever can.
    variance : (N, M) float
        σ_kj, per-axis measurement variance (m²) (the noise component's
        :meth:`~crnsim.model.noise.Noise.variance`; the paper's: InverseGamma(a, b)); NaN
        for a noise kind that sets it per measurement (``range``).
    rows_start : (N,) int
        First row of each target in the row arrays.
    position, velocity : (R, 2) float
        Position (m) and velocity (m/s) after the scene step of each live CPI.
    coverage : Coverage
        When each node can see each target (:mod:`crnsim.coverage`): one visit per visible
        pair for a sensing kind decided at birth, the runs of CPIs in view for a dynamic
        one (``visible`` is then whether the pair ever meets).
    nodes : (M, 2) float or None
        The nodes' positions (m) (the ``layout`` component's), None without positions.
    """

    n_cpi: int
    born: IntArray
    first: IntArray
    last: IntArray
    visible: BoolArray
    variance: FloatArray
    rows_start: IntArray
    position: FloatArray
    velocity: FloatArray
    coverage: Coverage
    nodes: FloatArray | None = None

    @property
    def arrays(self) -> Truth:
        """``first``, ``last``, ``rows_start`` and ``position``, for compiled code."""
        return Truth(self.first, self.last, self.rows_start, self.position)

    @property
    def n_targets(self) -> int:
        """Number of targets ever created."""
        return int(self.born.shape[0])

    @property
    def retired(self) -> IntArray:
        """CPI of retirement; ``n_cpi`` for targets live at the end."""
        return np.where(self.last >= self.n_cpi - 1, self.n_cpi, self.last + 1)

    @property
    def n_rows(self) -> IntArray:
        """Number of live CPIs of each target."""
        return np.maximum(self.last - self.first + 1, 0)

    def alive_at(self, ids: IntArray, cpi: int | IntArray) -> BoolArray:
        """Whether each target in ``ids`` is live in CPI ``cpi`` (a scalar or one per id)."""
        return (self.first[ids] <= cpi) & (cpi <= self.last[ids])

    def rows_at(self, ids: IntArray, cpi: int | IntArray) -> IntArray:
        """Rows of targets ``ids``, all live in CPI ``cpi`` (a scalar or one per id)."""
        return self.rows_start[ids] + (cpi - self.first[ids])

    def count_per_cpi(self, mask: BoolArray | None = None) -> IntArray:
        """(n_cpi,) number of live targets in each CPI (restricted to ``mask`` if given)."""
        every = np.ones(self.n_targets, dtype=np.bool_)
        return _live_count(self.first, self.last, self.n_cpi, every if mask is None else mask)

    def truth_table(self) -> pd.DataFrame:
        """One row per (CPI, live target): ``cpi``, ``target_id``, ``x``, ``y``, ``vx``, ``vy``."""
        n_rows = self.n_rows
        target = np.repeat(np.arange(self.n_targets), n_rows)
        cpi = np.arange(target.size) - np.repeat(self.rows_start, n_rows) + self.first[target]
        order = np.lexsort((target, cpi))
        return pd.DataFrame(
            {
                "cpi": cpi[order],
                "target_id": target[order],
                "x": self.position[order, 0],
                "y": self.position[order, 1],
                "vx": self.velocity[order, 0],
                "vy": self.velocity[order, 1],
            }
        )


def _draw_velocity(rng: np.random.Generator, n: int, sc: Scenario) -> FloatArray:
    speed = rng.uniform(sc.speed_min, sc.speed_max, n)
    heading = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack((speed * np.cos(heading), speed * np.sin(heading)))


def simulate_targets(scenario: Scenario, rng: np.random.Generator) -> TargetHistory:
    """Generate the ground truth of a whole run from the scene stream ``rng``."""
    sc = scenario
    n_cpi, m = sc.n_cpi, sc.n_nodes
    if isinstance(sc.components.targets, JournalTargets):  # its own sequential process
        js = simulate_journal(sc.components.targets, n_cpi, sc.dt, own_stream(rng, "targets"))
        visible = _drawn(sc.components.sensing, "visible", rng, js.start, m)
        variance = _drawn(sc.components.noise, "variance", rng, js.start, m)
        n_rows = np.maximum(js.last - js.first + 1, 0)
        return _history(
            sc, rng, js.born, js.first, js.last, visible, variance, js.rows_start, n_rows,
            js.position, js.velocity,
        )  # fmt: skip
    n_initial = int(rng.poisson(sc.mean_targets)) if sc.initial_scene == "steady" else 0
    births = rng.poisson(sc.birth_rate, n_cpi)
    born = np.concatenate(
        (np.full(n_initial, -1, dtype=np.intp), np.repeat(np.arange(n_cpi, dtype=np.intp), births))
    )
    n = born.size
    start_pos = rng.uniform(0.0, sc.region_size, (n, 2))
    start_vel = _draw_velocity(rng, n, sc)
    comps = sc.components
    visible = _drawn(comps.sensing, "visible", rng, start_pos, m)
    variance = _drawn(comps.noise, "variance", rng, start_pos, m)
    # Number of scene steps (move-turn-retire) a target takes until its retirement, the
    # first success of a Bernoulli(p_r) per step; the initial scene steps from CPI 0, a
    # target born in CPI b from CPI b + 1.
    steps = rng.geometric(sc.retire_prob, n)
    first = np.maximum(born, 0)
    first_step = born + 1
    retire_cpi = first_step + steps - 1  # may exceed the run: it outlives it
    last = np.minimum(retire_cpi - 1, n_cpi - 1)

    # Rows: one per live CPI, target-major.
    n_rows = np.maximum(last - first + 1, 0)
    rows_start = (np.cumsum(n_rows) - n_rows).astype(np.intp)
    total = int(n_rows.sum())
    # A turn in CPI c changes the velocity from c on; a target born in c does not turn in c.
    turn = rng.random(total) < sc.turn_prob
    turn[rows_start[(born >= 0) & (n_rows > 0)]] = False
    new_vel = _draw_velocity(rng, int(np.count_nonzero(turn)), sc)
    position = np.empty((total, 2))
    velocity = np.empty((total, 2))
    _move(born, n_rows, rows_start, start_pos, start_vel, turn, new_vel, sc.dt, position, velocity)

    if sc.retire_on_exit:
        target = np.repeat(np.arange(n, dtype=np.intp), n_rows)
        cpi = np.arange(total, dtype=np.intp) - np.repeat(rows_start, n_rows) + first[target]
        outside = ((position < 0.0) | (position > sc.region_size)).any(axis=1)
        first_out = np.full(n, np.iinfo(np.intp).max)
        np.minimum.at(first_out, target[outside], cpi[outside])
        exits = first_out <= last
        if exits.any():
            last = np.where(exits, first_out - 1, last)
            keep = cpi <= last[target]
            position, velocity = position[keep], velocity[keep]
            n_rows = np.maximum(last - first + 1, 0)
            rows_start = (np.cumsum(n_rows) - n_rows).astype(np.intp)

    return _history(
        sc, rng, born, first, last, visible, variance, rows_start, n_rows, position, velocity
    )


def _history(
    sc: Scenario,
    rng: np.random.Generator,
    born: IntArray,
    first: IntArray,
    last: IntArray,
    visible: BoolArray,
    variance: FloatArray,
    rows_start: IntArray,
    n_rows: IntArray,
    position: FloatArray,
    velocity: FloatArray,
) -> TargetHistory:
    """The history of targets made by a targets kind, with the nodes' positions (the layout's
    own stream) and what they cover (crnsim.coverage): the same for every kind."""
    comps, n_cpi, m = sc.components, sc.n_cpi, sc.n_nodes
    nodes = _positions(comps.layout, rng, m, region_of(comps))
    if comps.sensing.dynamic:
        coverage, visible = dynamic_coverage(
            comps.sensing, nodes, m, region_of(comps), first, n_rows, position, n_cpi
        )
    else:
        unseen = _live_count(first, last, n_cpi, np.asarray(~visible.any(axis=1)))
        coverage = static_coverage(visible, first, last, unseen)
    return TargetHistory(
        n_cpi=n_cpi,
        born=born,
        first=first,
        last=last,
        visible=visible,
        variance=variance,
        rows_start=rows_start,
        position=position,
        velocity=velocity,
        coverage=coverage,
        nodes=nodes,
    )


def _live_count(first: IntArray, last: IntArray, n_cpi: int, mask: BoolArray) -> IntArray:
    """(n_cpi,) number of targets in ``mask`` live in each CPI."""
    keep = (last >= first) & mask
    delta = np.zeros(n_cpi + 1, dtype=np.intp)
    np.add.at(delta, first[keep], 1)
    np.add.at(delta, last[keep] + 1, -1)
    return np.cumsum(delta[:-1])


def _positions(
    comp: Any, rng: np.random.Generator, n_nodes: int, region_size: float
) -> FloatArray | None:
    """The layout component's node positions, from its own stream, checked."""
    try:
        out = comp.positions(own_stream(rng, "layout"), n_nodes, region_size)
    except BaseException as exc:
        raise_user_error(exc, comp, "positions")
    return check_positions(comp, out, n_nodes)


def _drawn(comp: Any, method: str, rng: np.random.Generator, position: FloatArray, m: int) -> Any:
    """``comp.method(stream, position, m)``, checked: an (N, M) array of the family's type.

    The paper's components draw from the scene stream at the place the paper's run does;
    any other from a stream of its own. A user's error is named
    (:class:`~crnsim.errors.UserCodeError`); a wrong answer is a one-line ``UserCodeError``.
    """
    # "scene" is for crnsim's own classes only: a user's subclass of a paper component
    # inherits the attribute, and its draws would move every later draw of the scene.
    if comp.stream == "scene" and type(comp).__module__.startswith("crnsim."):
        stream = rng
    else:
        stream = own_stream(rng, comp.family)
        # The scene stream is left where the paper's default component leaves it, so that
        # the targets' lifetimes and turns are the paper's (common random numbers).
        fam = family(comp.family)
        getattr(fam.lookup(fam.default)(), method)(rng, position, m)
    n = position.shape[0]
    if method == "visible" and comp.dynamic:  # decided CPI by CPI (crnsim.coverage)
        return np.zeros((n, m), dtype=np.bool_)
    if method == "variance" and comp.per_measurement:  # set by the node stage
        return np.full((n, m), np.nan)
    try:
        out = getattr(comp, method)(stream, position.copy(), m)
    except BaseException as exc:
        raise_user_error(exc, comp, method)
    where = f"{qualified_name(comp)}.{method}"
    arr = np.asarray(out)
    if arr.shape != (n, m):
        raise UserCodeError(f"{where} returned shape {arr.shape}, expected ({n}, {m})")
    if method == "visible":
        if arr.dtype != np.bool_:
            raise UserCodeError(f"{where} returned dtype {arr.dtype}, expected bool")
        return np.array(arr, dtype=np.bool_)
    if arr.dtype.kind not in "fiu":
        raise UserCodeError(f"{where} returned dtype {arr.dtype}, expected float")
    arr = np.array(arr, dtype=np.float64)
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise UserCodeError(f"{where} returned a variance that is not finite and positive")
    return arr


@njit
def _move(
    born: IntArray,
    n_rows: IntArray,
    rows_start: IntArray,
    start_pos: FloatArray,
    start_vel: FloatArray,
    turn: BoolArray,
    new_vel: FloatArray,
    dt: float,
    position: FloatArray,
    velocity: FloatArray,
) -> None:
    """Fill each target's rows, in place: its position and the velocity it holds after the
    CPI's turn.

    The first row holds the birth position (the initial scene's is moved once first); every
    later row adds the velocity of the row before times ``dt``. A row with ``turn`` takes
    the next of ``new_vel`` (in row order).
    """
    k = 0
    for j in range(n_rows.shape[0]):
        r = rows_start[j]
        vx, vy = start_vel[j, 0], start_vel[j, 1]
        x, y = start_pos[j, 0], start_pos[j, 1]
        if born[j] < 0:
            x += vx * dt
            y += vy * dt
        for i in range(n_rows[j]):
            if i > 0:
                x += vx * dt
                y += vy * dt
            if turn[r]:
                vx, vy = new_vel[k, 0], new_vel[k, 1]
                k += 1
            position[r, 0] = x
            position[r, 1] = y
            velocity[r, 0] = vx
            velocity[r, 1] = vy
            r += 1
