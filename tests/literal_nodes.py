"""A literal reference for the node stage: CPI by CPI, one track object at a time.

It shares no code with crnsim (``crnsim.nodes``, ``crnsim.kalman``, ``crnsim.fusion_center``):
the filter is the textbook constant-velocity Kalman filter on plain 4×4 numpy matrices, each
node track is a Python object, and every CPI is a Python loop over the tracks. Its inputs are
the ground truth (the target process is checked on its own, against tests/literal_targets.py),
the update schedule and the measurement-noise generator; the noise is drawn one measurement
at a time, ``rng.standard_normal(2)``, in the order the engine's documentation gives
(time-major: CPI, then track).

The node stage is what a node does by itself: its filters, its track lives (initiation at the
first measurement, retirement by the timeout τ), its interesting CPIs, and what it would report
at each update period. The flag A_k of Algorithm 1 is raised and held by the node but lowered by
the FC when it selects the node; crnsim computes it at the FC, in closed form, from each node's
last interesting CPI (``NodeBlock.last_event``, the node stage's output). So this module gives
the node's side (``last_event``) and, separately, Algorithm 1 itself (:func:`algorithm1_flags`),
driven by the selections a run made.

Readings of docs/model.md taken here, where it leaves a detail open (each is what the engine's
docstrings say too; none is the reference copying the engine's code):

* Order of one CPI at a node: first the timeout (a track due to retire in CPI n is gone before
  anything else happens in n: it is not predicted, measured or reported in n), then every held
  track is predicted one CPI, then the tracks of targets first live in n are started, then the
  measurements are taken, then, after an update CPI, the snapshot is taken.
* Order of the noise draws within a CPI (model.md says only that each node measures every live
  target it can see): the held tracks in the order they were started, that is by the CPI of
  initiation, then target id, then node; the tracks started in this CPI come last, in the same
  order. One draw of two standard normals per measurement; z = position + √σ · (n₁, n₂).
* A track is predicted in every CPI it is held after its first, measured or not; its update
  uses the prediction of the same CPI, and the innovation is ‖z − H x_pred‖ of that prediction.
  The initiating measurement has no innovation (NaN), and a coasting CPI has none either.
* Q = q G Gᵀ, G = [[dt²/2 · I], [dt · I]], the filter predicting over dt seconds per CPI.
* Timeout, ``timeout_unit = "cpi"``: a held track whose target is not live in CPI n misses that
  CPI; at its τ-th consecutive miss it is retired (in CPI l + τ, l its last measurement), so it
  coasts τ − 1 CPIs. ``"update"``: after each update CPI at which a held track was not measured,
  it has missed one more update period (the update period right after CPI l does not count, it
  saw the measurement); a track that has missed τ update periods is retired in the next CPI.
  A track still held at the end of the run is never retired (``retired = n_cpi``).
* Interesting CPI of node k: one of its tracks started, retired, or updated with an innovation
  ≥ d_I, in that CPI.
* Snapshot after update CPI u: every track the node holds at the end of CPI u (coasting ones
  included), with its filtered state, its covariance, σ_kj (``report_variance =
  "measurement"``) and the filter's per-axis position variance P[0, 0] (``"filter"``; P[0, 0]
  equals P[1, 1] for this filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The order in which a run's seed spawns its streams (docs/model.md, "Streams").
STREAM_ORDER = ("scene", "schedule", "noise", "policy")


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` of a run with this seed: the child of
    ``SeedSequence(seed).spawn(4)`` at the stream's place in :data:`STREAM_ORDER`."""
    children = np.random.SeedSequence(seed).spawn(len(STREAM_ORDER))
    return np.random.default_rng(children[STREAM_ORDER.index(name)])


def update_schedule(sc: Any, seed: int) -> list[bool]:
    """Whether an update period follows each CPI: one uniform per CPI from the schedule
    stream, below P_u."""
    u = stream(seed, "schedule").random(sc.n_cpi)
    return [bool(x < sc.update_prob) for x in u]


@dataclass
class Track:
    """One node's track of one target."""

    node: int
    target: int
    sigma: float  # σ_kj, the per-axis measurement variance
    started: int
    x: np.ndarray  # [x, y, vx, vy]
    p: np.ndarray  # 4×4
    last_measured: int
    retired: int = -1  # CPI of retirement by the timeout; n_cpi if held at the end
    missed_cpis: int = 0
    missed_updates: int = 0


@dataclass
class Report:
    """One row of a node's snapshot at an update period."""

    node: int
    target: int
    x: np.ndarray
    p: np.ndarray
    sigma: float
    filter_variance: float

    def variance(self, report_variance: str) -> float:
        """The variance the node reports under ``report_variance``."""
        return self.sigma if report_variance == "measurement" else self.filter_variance


@dataclass
class NodeRun:
    """What the literal node stage did in a run.

    ``tracks``: every track, in the order started. ``after[(cpi, node, target)]`` = (state,
    covariance, innovation) of each held track at the end of each CPI; ``measured[(cpi, node,
    target)]`` = (zx, zy, σ). ``interesting[n][k]``; ``update_cpis``; ``last_event[i][k]``:
    node k's last interesting CPI at or before the i-th update CPI (None if none);
    ``snapshots[i]``: the reports of the i-th update period, in the node stage's order.
    """

    tracks: list[Track] = field(default_factory=list)
    after: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, float]] = field(
        default_factory=dict
    )
    measured: dict[tuple[int, int, int], tuple[float, float, float]] = field(default_factory=dict)
    interesting: list[list[bool]] = field(default_factory=list)
    update_cpis: list[int] = field(default_factory=list)
    last_event: list[list[int | None]] = field(default_factory=list)
    snapshots: list[list[Report]] = field(default_factory=list)


def cv_matrices(dt: float, q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F, Q = q G Gᵀ and H of the constant-velocity model, written out."""
    f = np.array(
        [
            [1.0, 0.0, dt, 0.0],
            [0.0, 1.0, 0.0, dt],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    g = np.array([[dt * dt / 2.0, 0.0], [0.0, dt * dt / 2.0], [dt, 0.0], [0.0, dt]])
    h = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    return f, q * (g @ g.T), h


def literal_nodes(
    sc: Any,
    positions: dict[tuple[int, int], tuple[float, float]],
    visible: np.ndarray,
    variance: np.ndarray,
    is_update: list[bool],
    noise: np.random.Generator,
    *,
    nodes: np.ndarray | None = None,
    disk: float | None = None,
    range_noise: tuple[float, float, float] | None = None,
) -> NodeRun:
    """Run every node, CPI by CPI, one track object at a time.

    Parameters
    ----------
    sc
        The scenario (its fields are read by name).
    positions
        ``{(cpi, target id): (x, y)}`` for every live target in every CPI.
    visible, variance
        (targets, nodes): whether node k can see target j, and σ_kj.
    is_update
        Whether an update period follows each CPI.
    noise
        The measurement-noise generator, fresh.
    nodes, disk
        The nodes' positions and, if ``disk`` is given, the radius within which a node sees
        a target (in every CPI anew; ``visible`` is then not read).
    range_noise
        (σ₀, r, d_min): the variance of each measurement is (σ₀ · max(d, d_min) / r)², d
        the range from the node (``variance`` is then not read).

    With ``disk``, a target leaves a node's view and may come back: a held track whose node
    does not see its target misses the CPI (as when the target is gone), a node that sees a
    target and holds no track of it starts one, and a target that leaves a node's view while
    live, or comes back into the view of a node still holding its track, makes the node's
    CPI interesting.
    """
    f, q, h = cv_matrices(sc.dt, sc.process_noise)
    m, tau, n_cpi = sc.n_nodes, sc.track_timeout, sc.n_cpi

    def sees(n: int, j: int, k: int) -> bool:
        if (n, j) not in positions:
            return False
        if disk is None:
            return bool(visible[j, k])
        assert nodes is not None
        px, py = positions[(n, j)]
        return math.hypot(px - nodes[k][0], py - nodes[k][1]) <= disk

    def sigma(n: int, j: int, k: int) -> float:
        if range_noise is None:
            return float(variance[j, k])
        assert nodes is not None
        s0, r, d_min = range_noise
        px, py = positions[(n, j)]
        d = max(math.hypot(px - nodes[k][0], py - nodes[k][1]), d_min)
        return (s0 * d / r) ** 2

    run = NodeRun()
    held: list[Track] = []
    last: list[int | None] = [None] * m
    live_at: dict[int, list[int]] = {}
    for cpi, j in sorted(positions):
        live_at.setdefault(cpi, []).append(j)
    for n in range(n_cpi):
        events = [False] * m
        # 1. The timeout.
        still = []
        for tr in held:
            if sc.timeout_unit == "cpi":
                # CPI n is a miss if the node does not see the target in it; the τ-th miss
                # in a row retires the track.
                if not sees(n, tr.target, tr.node):
                    tr.missed_cpis += 1
                gone = tr.missed_cpis >= tau
            else:
                # τ update periods were missed (counted at the end of update CPIs): retired
                # in the next CPI, whether or not the target is back in view in it.
                gone = tr.missed_updates >= tau
            if gone:
                tr.retired = n
                events[tr.node] = True
                continue
            still.append(tr)
        held = still
        # 2. Predict every held track.
        for tr in held:
            tr.x = f @ tr.x
            tr.p = f @ tr.p @ f.T + q
        # 2b. A target that left a node's view alive, or came back into it: an event.
        for tr in held:
            live, before = (n, tr.target) in positions, n > tr.started
            if live and before and sees(n, tr.target, tr.node) != sees(n - 1, tr.target, tr.node):
                events[tr.node] = True
        # 3. Start a track for every node that sees a target and holds no track of it (in
        # the paper's model: every node that can see a target, in its first live CPI), by
        # target then node.
        holding = {(tr.node, tr.target) for tr in held}
        new = []
        for j in sorted(live_at.get(n, [])):
            for k in range(m):
                if (k, j) not in holding and sees(n, j, k):
                    new.append(Track(k, j, math.nan, n, np.zeros(4), np.zeros((4, 4)), n))
        # 4. Measure, in the order of the noise stream: the held tracks, then the new ones.
        innovation: dict[int, float] = {}
        for tr in held + new:
            if not sees(n, tr.target, tr.node):
                continue  # coasting
            px, py = positions[(n, tr.target)]
            n1, n2 = noise.standard_normal(2)
            tr.sigma = sigma(n, tr.target, tr.node)
            sd = math.sqrt(tr.sigma)
            z = np.array([px + n1 * sd, py + n2 * sd])
            run.measured[(n, tr.node, tr.target)] = (float(z[0]), float(z[1]), tr.sigma)
            tr.last_measured = n
            tr.missed_cpis = 0
            tr.missed_updates = 0
            if tr.started == n:  # initiation at rest
                tr.x = np.array([z[0], z[1], 0.0, 0.0])
                tr.p = np.diag([tr.sigma, tr.sigma, sc.speed_max**2, sc.speed_max**2])
                events[tr.node] = True
                continue
            y = z - h @ tr.x
            s = h @ tr.p @ h.T + tr.sigma * np.eye(2)
            gain = tr.p @ h.T @ np.linalg.inv(s)
            tr.x = tr.x + gain @ y
            tr.p = (np.eye(4) - gain @ h) @ tr.p
            innovation[id(tr)] = float(np.linalg.norm(y))
            if innovation[id(tr)] >= sc.flag_threshold:
                events[tr.node] = True
        held = held + new
        run.tracks += new
        for tr in held:
            run.after[(n, tr.node, tr.target)] = (
                tr.x.copy(),
                tr.p.copy(),
                innovation.get(id(tr), math.nan),
            )
        run.interesting.append(events)
        for k in range(m):
            if events[k]:
                last[k] = n
        # 5. After an update CPI: the snapshot, and one more missed update period for every
        # held track not measured in this CPI.
        if is_update[n]:
            run.update_cpis.append(n)
            run.last_event.append(list(last))
            run.snapshots.append(
                [
                    Report(tr.node, tr.target, tr.x.copy(), tr.p.copy(), tr.sigma, tr.p[0, 0])
                    for tr in held
                ]
            )
            for tr in held:
                if tr.last_measured < n:
                    tr.missed_updates += 1
    for tr in held:
        tr.retired = n_cpi
    return run


def algorithm1_flags(
    interesting: list[list[bool]], selected_after: dict[int, list[int]], a_max: int
) -> list[list[bool]]:
    """Algorithm 1, literally: A_k after each CPI's node processing, before that CPI's update
    period; ``selected_after[n]`` are the nodes the FC selects in the update period after CPI
    n, whose flags it lowers then.

    The node's part, per CPI: an interesting CPI sets A_k = 1 and a = 1; otherwise, if A_k = 1,
    a = a + 1; then, if a > a_max, A_k = 0.
    """
    m = len(interesting[0]) if interesting else 0
    flag, count = [False] * m, [0] * m
    out = []
    for n, events in enumerate(interesting):
        for k in range(m):
            if events[k]:
                flag[k], count[k] = True, 1
            elif flag[k]:
                count[k] += 1
            if count[k] > a_max:
                flag[k] = False
        out.append(list(flag))
        for k in selected_after.get(n, []):
            flag[k] = False
    return out
