"""Node positions, disk coverage and range noise (the journal's network), checked against
references that share no code with crnsim: a per-row distance check for the visits, the
region's covered fraction computed by numerical integration, the literal node stage
(tests/literal_nodes.py) for the filters, tracks and flags, and Stone Soup's Kalman filter
for range-dependent measurement noise."""

from __future__ import annotations

import datetime as dt_mod
import math

import numpy as np
import pytest

from crnsim import Scenario, simulate
from crnsim.errors import ConfigError
from crnsim.model.sensing import DiskSensing
from crnsim.nodes import NEVER
from crnsim.simulation import simulate_network, streams
from crnsim.targets import simulate_targets
from tests.literal_nodes import literal_nodes, stream, update_schedule

RTOL = 1e-9

DISK = {"layout.kind": "uniform", "sensing.kind": "disk"}
RANGE = {**DISK, "noise.kind": "range", "noise.sigma0": 2.0}

#: Networks whose targets leave and re-enter the nodes' disks while their tracks are still
#: held: small disks, agile targets, long timeouts.
NETWORKS = {
    "disk": {**DISK, "sensing.coverage": 0.05, "track_timeout": 12, "turn_prob": 0.1},
    "disk-range": {**RANGE, "sensing.coverage": 0.05, "track_timeout": 12, "turn_prob": 0.1},
    "range-update": {
        **RANGE,
        "timeout_unit": "update",
        "track_timeout": 3,
        "turn_prob": 0.2,
        "speed_max": 8.0,
    },
    "fixed-dt": {
        "layout.kind": "fixed",
        "layout.at": [[200.0, 200.0], [500.0, 500.0], [800.0, 300.0], [300.0, 800.0]],
        "n_nodes": 4,
        "capacity": 2,
        "sensing.kind": "disk",
        "sensing.coverage": 0.15,
        "noise.kind": "range",
        "noise.reference": 50.0,
        "noise.min_range": 20.0,
        "dt": 0.5,
        "track_timeout": 15,
        "turn_prob": 0.1,
        "speed_max": 10.0,
        "region_size": 1000.0,
    },
}


def radius(sc: Scenario) -> float:
    comp = sc.components.sensing
    assert isinstance(comp, DiskSensing)
    return math.sqrt(comp.coverage * sc.region_size**2 / math.pi)


def positions_of(truth) -> dict[tuple[int, int], tuple[float, float]]:
    table = truth.truth_table()
    return {
        (int(c), int(j)): (float(x), float(y))
        for c, j, x, y in table[["cpi", "target_id", "x", "y"]].itertuples(index=False)
    }


def reference(sc: Scenario, seed: int, truth):
    noise = sc.components.noise
    rn = None
    if sc.get("noise.kind") == "range":
        rn = (noise.sigma0, noise.reference or radius(sc), noise.min_range)
    return literal_nodes(
        sc,
        positions_of(truth),
        truth.visible,
        truth.variance,
        update_schedule(sc, seed),
        stream(seed, "noise"),
        nodes=truth.nodes.tolist(),
        disk=radius(sc),
        range_noise=rn,
    )


def close(got, want, scale: float) -> bool:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return bool(np.all(np.abs(got - want) <= RTOL * np.maximum(np.abs(want), scale)))


# --- the scenario: what needs what ---------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "says"),
    [
        ({"sensing.kind": "disk"}, "field 'sensing.kind': 'disk' needs node positions"),
        ({"noise.kind": "range", "noise.reference": 5.0}, "field 'noise.kind': 'range' needs"),
        ({"layout.kind": "uniform", "noise.kind": "range"}, "field 'noise.reference'"),
        ({"layout.kind": "fixed", "layout.at": [[0.0, 0.0]]}, "1 positions for n_nodes = 15"),
        ({"layout.kind": "fixed", "layout.at": [[0.0]], "n_nodes": 1}, "1 coordinates"),
        ({"sensing.kind": "disk", "layout.kind": "uniform", "sensing.coverage": 0.0}, "greater"),
    ],
)
def test_what_a_component_needs_is_one_line(changes, says):
    with pytest.raises(ConfigError, match=says) as err:
        Scenario(**changes)
    assert "\n" not in str(err.value)


def test_the_paper_network_is_unchanged_by_a_layout():
    """Positions come from the layout's own stream: with the paper's sensing and noise a
    layout changes no draw of the run."""
    plain = simulate(Scenario(n_cpi=300), "aoi", 4)
    placed = simulate(Scenario(n_cpi=300, **{"layout.kind": "uniform"}), "aoi", 4)
    assert placed.periods.equals(plain.periods)


def test_disk_coverage_keeps_the_targets_of_the_paper():
    """Common random numbers: disk sensing and range noise leave the targets' draws where
    the paper's run has them."""
    sc = Scenario(n_cpi=300)
    a = simulate_targets(sc, np.random.default_rng(3))
    b = simulate_targets(Scenario(n_cpi=300, **RANGE), np.random.default_rng(3))
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.first, b.first)
    assert np.isnan(b.variance).all() and not np.isnan(a.variance).any()


def test_layouts_place_the_nodes():
    uni = simulate_targets(Scenario(n_cpi=5, **DISK), np.random.default_rng(0)).nodes
    assert uni.shape == (15, 2) and (uni >= 0).all() and (uni <= 1000).all()
    other = simulate_targets(Scenario(n_cpi=5, **DISK), np.random.default_rng(1)).nodes
    assert not np.array_equal(uni, other)  # a new layout for every run
    small = {**DISK, "layout.size": 10.0}
    assert (
        simulate_targets(Scenario(n_cpi=5, **small), np.random.default_rng(0)).nodes <= 10
    ).all()
    at = [[1.0, 2.0], [3.0, 4.0]]
    sc = Scenario(n_nodes=2, capacity=1, **{"layout.kind": "fixed", "layout.at": at})
    assert simulate_targets(sc, np.random.default_rng(0)).nodes.tolist() == at
    assert simulate_targets(Scenario(n_cpi=5), np.random.default_rng(0)).nodes is None


# --- the visits against a per-row check ----------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1])
def test_visits_are_the_runs_of_cpis_in_view(seed):
    sc = Scenario(n_cpi=400, **{**DISK, "sensing.coverage": 0.05, "turn_prob": 0.1})
    truth = simulate_targets(sc, np.random.default_rng(seed))
    r = radius(sc)
    pos = positions_of(truth)
    nodes = truth.nodes.tolist()
    want = []  # (target, node, start, end), by a plain walk over each pair's live CPIs
    uncovered = [0] * sc.n_cpi
    for j in range(truth.n_targets):
        cpis = [c for c in range(truth.first[j], truth.last[j] + 1)]
        seen = {c: [math.hypot(*np.subtract(pos[(c, j)], nodes[k])) <= r for k in range(15)]
                for c in cpis}  # fmt: skip
        for c in cpis:
            uncovered[c] += not any(seen[c])
        for k in range(15):
            start = None
            for c in [*cpis, None]:
                inside = c is not None and seen[c][k]
                if inside and start is None:
                    start = c
                if not inside and start is not None:
                    want.append((j, k, start, c - 1 if c is not None else cpis[-1]))
                    start = None
    cov = truth.coverage
    got = list(
        zip(
            cov.target.tolist(),
            cov.node.tolist(),
            cov.start.tolist(),
            cov.end.tolist(),
            strict=True,
        )
    )
    assert got == sorted(want)
    assert cov.uncovered.tolist() == uncovered
    pairs = [(j, k) for j, k, *_ in want]
    assert len(pairs) > len(set(pairs)) > 20  # some pairs meet more than once
    ever = np.zeros_like(truth.visible)
    for j, k in pairs:
        ever[j, k] = True
    np.testing.assert_array_equal(truth.visible, ever)


def test_a_small_chunk_gives_the_same_visits(monkeypatch):
    import crnsim.coverage as coverage

    sc = Scenario(n_cpi=300, **DISK)
    whole = simulate_targets(sc, np.random.default_rng(5)).coverage
    monkeypatch.setattr(coverage, "CHUNK_CELLS", 37)  # a few targets, or one, per chunk
    small = simulate_targets(sc, np.random.default_rng(5)).coverage
    for name in ("target", "node", "start", "end", "uncovered"):
        np.testing.assert_array_equal(getattr(small, name), getattr(whole, name))


def edge_corrected_coverage(m: int, c: float, side: float = 1000.0, grid: int = 200) -> float:
    """E_x[1 − (1 − A(x)/L²)^M] for M nodes uniform in the square: A(x) the area of the disk
    of radius r = √(cL²/π) around x inside the square, integrated numerically (midpoint rule
    over x, Gauss–Legendre over the disk's chords)."""
    r = math.sqrt(c * side**2 / math.pi)
    xs = (np.arange(grid) + 0.5) * side / grid
    x1, x2 = np.meshgrid(xs, xs, indexing="ij")
    x1, x2 = x1.ravel(), x2.ravel()
    # A(x) = ∫ chord length dy1 over the disk's rows y1 = x1 + r sin θ (dy1 = r cos θ dθ).
    lo = np.arcsin(np.clip(-x1 / r, -1, 1))
    hi = np.arcsin(np.clip((side - x1) / r, -1, 1))
    nodes, weights = np.polynomial.legendre.leggauss(400)
    theta = lo[:, None] + (hi - lo)[:, None] * (nodes[None, :] + 1) / 2
    half = r * np.cos(theta)
    chord = np.minimum(side, x2[:, None] + half) - np.maximum(0.0, x2[:, None] - half)
    area = ((chord * r * np.cos(theta)) * weights[None, :]).sum(axis=1) * (hi - lo) / 2
    return float(np.mean(1 - (1 - area / side**2) ** m))


def test_the_covered_fraction_is_the_edge_corrected_law():
    """The share of the region some node sees, over many uniform layouts, equals
    E[1 − (1 − A(x)/L²)^M] (→ 1 − e^(−Mc) far from the edges, for Poisson(M) nodes), within
    ±0.3 percentage points."""
    m, c, side = 20, 0.1, 1000.0
    sensing = DiskSensing(coverage=c)
    rng = np.random.default_rng(0)
    from crnsim.model.layout import UniformLayout

    layout = UniformLayout()
    points = rng.uniform(0, side, (4000, 2))
    shares = [
        sensing.sees(points, layout.positions(rng, m, side), side).any(axis=1).mean()
        for _ in range(1500)
    ]
    measured = float(np.mean(shares))
    want = edge_corrected_coverage(m, c, side)
    assert abs(measured - want) < 0.003, (measured, want)
    no_edges = 1 - (1 - c) ** m
    assert want < no_edges - 0.02  # the edge correction matters: it is not the plain law
    assert abs(no_edges - (1 - math.exp(-m * c))) < 0.02


# --- the node stage against the literal reference ------------------------------------------


@pytest.mark.parametrize("name", list(NETWORKS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_node_stage_with_coverage_equals_the_literal_reference(name, seed):
    sc = Scenario(**{"n_cpi": 250, **NETWORKS[name]})
    truth, hist = simulate_network(sc, streams(seed), block_cpis=17)
    ref = reference(sc, seed, truth)

    lives = [(t.node, t.target, t.started, t.last_measured, t.retired) for t in ref.tracks]
    got = list(
        zip(
            hist.node.tolist(),
            hist.target.tolist(),
            hist.started.tolist(),
            hist.last_measured.tolist(),
            hist.retired.tolist(),
            strict=True,
        )
    )
    assert got == lives
    # The run exercises what is new: tracks measured in more than one visit, and tracks
    # retired while their target is live.
    visits = np.diff(hist.visit_offsets)
    assert (visits > 1).sum() >= 1, name
    alive_at_retirement = hist.retired < np.minimum(truth.last[hist.target], sc.n_cpi - 1)
    assert alive_at_retirement.sum() >= 5

    np.testing.assert_array_equal(hist.interesting, np.array(ref.interesting))
    want_last = [[NEVER if v is None else v for v in row] for row in ref.last_event]
    assert hist.last_event.tolist() == want_last

    pos_scale = sc.region_size + sc.speed_max * sc.dt * sc.n_cpi
    for i, reports in enumerate(ref.snapshots):
        rows = hist.snapshot(i)
        trk = hist.snap_track[rows]
        assert list(zip(hist.node[trk].tolist(), hist.target[trk].tolist(), strict=True)) == [
            (r.node, r.target) for r in reports
        ]
        if not reports:
            continue
        assert close(hist.snap_pos[rows], [r.x[:2] for r in reports], pos_scale), i
        assert close(hist.snap_vel[rows], [r.x[2:] for r in reports], sc.speed_max), i
        assert close(hist.snap_var[rows], [r.sigma for r in reports], 1e-300), i
        b = hist.snap_cov[rows]
        full = np.einsum("nab,ij->naibj", b[:, [[0, 1], [1, 2]]], np.eye(2)).reshape(-1, 4, 4)
        want = np.array([r.p for r in reports])
        assert close(full, want, float(np.abs(want).max()) * 1e-3), i


def test_leaving_and_entering_raise_the_flag():
    """A target that leaves a node's disk alive makes the node's next CPI interesting; one
    that comes back into the disk of a node still holding its track makes that CPI
    interesting."""
    sc = Scenario(**{"n_cpi": 250, **NETWORKS["disk"]})
    truth, hist = simulate_network(sc, streams(0))
    cov = truth.coverage
    left = cov.end < truth.last[cov.target]
    assert left.sum() > 10
    assert hist.interesting[cov.end[left] + 1, cov.node[left]].all()
    later = np.ones(hist.visit_start.size, dtype=bool)
    later[hist.visit_offsets[:-1]] = False  # a track's first visit is its initiation
    assert later.sum() >= 2
    node_of_visit = np.repeat(hist.node, np.diff(hist.visit_offsets))
    assert hist.interesting[hist.visit_start[later], node_of_visit[later]].all()


def test_the_fc_is_told_the_range_variance():
    """Traced measurements carry σ(d)² with d the range from the node, and every node
    measures only inside its disk; the FC receives each track's last measured variance."""
    from tests.test_literal_nodes import Recorder

    sc = Scenario(**{"n_cpi": 150, **NETWORKS["disk-range"]})
    policy = Recorder()
    res = simulate(sc, policy, 1, trace=True)
    truth, _ = simulate_network(sc, streams(1))
    meas = res.trace["measurements"]
    pos = positions_of(truth)
    r = radius(sc)
    raw = np.array(
        [
            math.hypot(*np.subtract(pos[(c, j)], truth.nodes[k]))
            for c, j, k in zip(meas.cpi, meas.target_id, meas.node, strict=True)
        ]
    )
    assert (raw <= r * (1 + 1e-12)).all() and len(raw) > 500
    assert close(meas.variance.to_numpy(), (2.0 * np.maximum(raw, 1.0) / r) ** 2, 1e-300)
    ref = reference(sc, 1, truth)
    for i, (reports, chosen) in enumerate(zip(ref.snapshots, policy.selected, strict=True)):
        want = sorted((q.node, q.target, q.sigma) for q in reports if q.node in chosen)
        got = policy.reports[i]
        assert [g[:2] for g in got] == [w[:2] for w in want], i
        assert close([g[2] for g in got], [w[2] for w in want], 1e-300), i


@pytest.mark.parametrize("policy", ["aoi", "ucb", "random"])
def test_the_fc_on_a_disk_network_equals_literal_algorithm_2(policy):
    """The FC's steps on a network whose FC tracks are retired while another node still
    sees the target, and started again by its next report."""
    from crnsim.policies import make_policy
    from crnsim.simulation import run_fusion_center
    from tests.reference import fusion_center_literal
    from tests.test_fusion_center import _check

    sc = Scenario(**{"n_cpi": 300, **NETWORKS["disk-range"], "capacity": 3})
    truth, history = simulate_network(sc, streams(6))
    got = run_fusion_center(sc, truth, history, make_policy(policy), np.random.default_rng(5))
    ref = fusion_center_literal(sc, truth, history, make_policy(policy), np.random.default_rng(5))
    _check(got, ref)
    started = int(got.periods["n_started"].sum())
    assert started > len(set(got.errors["track_id"])) + 5  # ids started more than once


# --- range noise against Stone Soup -------------------------------------------------------


def test_the_node_filter_with_range_noise_equals_stone_soup():
    """One node track of a range-noise run, its measurements fed to Stone Soup's Kalman
    predictor and updater with each measurement's own R = σ(d)²·I₂, equals the engine's
    filtered states to 1e-9 (coasting CPIs are predictions)."""
    stonesoup = pytest.importorskip("stonesoup")
    del stonesoup
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.array import CovarianceMatrix, StateVector
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import GaussianState
    from stonesoup.updater.kalman import KalmanUpdater

    class PiecewiseCV(ConstantVelocity):
        """crnsim's Q = q·G·Gᵀ (discrete white acceleration) on Stone Soup's CV."""

        def covar(self, time_interval, **kwargs):
            d = time_interval.total_seconds()
            q = self.noise_diff_coeff
            return CovarianceMatrix(q * np.array([[d**4 / 4, d**3 / 2], [d**3 / 2, d**2]]))

    sc = Scenario(**{"n_cpi": 250, **NETWORKS["disk-range"]})
    res = simulate(sc, "aoi", 2, trace=True)
    meas, nt = res.trace["measurements"], res.trace["node_tracks"]
    # The longest-held track that was measured in two visits or more.
    _, hist = simulate_network(sc, streams(2))
    multi = np.flatnonzero(np.diff(hist.visit_offsets) > 1)
    t = multi[np.argmax((hist.retired - hist.started)[multi])]
    k, j = int(hist.node[t]), int(hist.target[t])
    held = range(int(hist.started[t]), int(hist.retired[t]))
    z = {
        int(c): (x, y, v)
        for c, x, y, v in meas[(meas.node == k) & (meas.target_id == j)][
            ["cpi", "zx", "zy", "variance"]
        ].itertuples(index=False)
        if c in held
    }
    states = nt[(nt.node == k) & (nt.target_id == j)].set_index("cpi")
    axis = PiecewiseCV(noise_diff_coeff=sc.process_noise)
    predictor = KalmanPredictor(CombinedLinearGaussianTransitionModel([axis, axis]))
    updater = KalmanUpdater(measurement_model=None)
    t0 = dt_mod.datetime(2000, 1, 1)
    state = None
    coasted = 0
    for n in held:
        ts = t0 + dt_mod.timedelta(seconds=n * sc.dt)
        if state is None:
            zx, zy, v = z[n]
            v2 = sc.speed_max**2
            state = GaussianState(
                StateVector([zx, 0.0, zy, 0.0]), CovarianceMatrix(np.diag([v, v2, v, v2])), ts
            )
        else:
            state = predictor.predict(state, timestamp=ts)
            if n in z:
                zx, zy, v = z[n]
                model = LinearGaussian(4, (0, 2), CovarianceMatrix(v * np.eye(2)))
                det = Detection(StateVector([zx, zy]), timestamp=ts, measurement_model=model)
                state = updater.update(SingleHypothesis(state, det))
            else:
                coasted += 1
        want = np.asarray(state.state_vector, dtype=float).ravel()[[0, 2, 1, 3]]
        got = states.loc[n, ["x", "y", "vx", "vy"]].to_numpy(dtype=float)
        assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * sc.region_size), n
    assert coasted >= 1 and len(z) > 10


def test_the_animation_draws_the_nodes_and_their_disks():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from crnsim.animation import animation_figure

    sc = Scenario(n_nodes=6, capacity=2, n_cpi=60, **DISK)
    res = simulate(sc, "aoi", 0, trace=True)
    layout = res.trace["layout"]
    assert layout["node"].tolist() == list(range(6))
    fig, anim = animation_figure(res, max_frames=3)
    anim._init_draw()  # as saving does: the frame drawn, no "deleted without rendering"
    anim._draw_frame(1)
    scene = fig.axes[0]
    disks = [p for p in scene.patches if isinstance(p, Circle)]
    assert len(disks) == 6
    assert {tuple(np.round(d.center, 6)) for d in disks} == {
        tuple(np.round(xy, 6)) for xy in layout[["x", "y"]].to_numpy()
    }
    assert all(abs(d.radius - radius(sc)) < 1e-9 for d in disks)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "Radar node (number)" in labels and "What a node sees" in labels
    plain = simulate(Scenario(n_nodes=6, capacity=2, n_cpi=60), "aoi", 0, trace=True)
    assert "layout" not in plain.trace
    fig2, anim2 = animation_figure(plain, max_frames=3)
    anim2._init_draw()
    assert "Radar node (number)" not in [t.get_text() for t in fig2.legends[0].get_texts()]
    plt.close(fig)
    plt.close(fig2)


@pytest.mark.parametrize("block", [1, 13])
def test_a_disk_network_does_not_depend_on_the_block_size(block):
    sc = Scenario(**{"n_cpi": 200, **NETWORKS["disk-range"]})
    _, whole = simulate_network(sc, streams(3))
    _, blocked = simulate_network(sc, streams(3), block_cpis=block)
    for name in ("interesting", "last_event", "snap_track", "snap_pos", "snap_cov", "snap_var"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(blocked, name), name)


def test_a_network_nobody_sees_runs():
    """No visit at all (one node far from every target): no track, every target missed."""
    sc = Scenario(
        n_nodes=1,
        capacity=1,
        n_cpi=50,
        **{"layout.kind": "fixed", "layout.at": [[-1e6, -1e6]], "sensing.kind": "disk"},
    )
    res = simulate(sc, "aoi", 0)
    assert (res.periods["n_tracks"] == 0).all()
    assert (res.periods["n_unobservable"] == res.periods["n_targets"]).all()


@pytest.mark.parametrize(
    "name",
    [n for n in __import__("crnsim.policies").policies.available() if not n.startswith("broken")],
)
def test_every_policy_runs_on_a_disk_network(name):
    sc = Scenario(n_cpi=200, capacity=2, **RANGE)
    a = simulate(sc, name, seed=4)
    b = simulate(sc, name, seed=4)
    assert a.periods.equals(b.periods)
    assert np.isfinite(a.summary()["mean_gospa"])


def test_a_sweep_varies_the_coverage_of_a_disk_network(tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from crnsim.cli import app

    sweep = tmp_path / "disk.toml"
    sweep.write_text(
        'runs = 2\nseed = 1\npolicies = ["aoi", "random"]\n'
        '[scenario]\nn_cpi = 150\n[scenario.layout]\nkind = "uniform"\n'
        '[scenario.sensing]\nkind = "disk"\n'
        '[grid]\n"sensing.coverage" = [0.02, 0.3]\n'
    )
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 0, res.output
    runs = pd.read_parquet(out / "runs.parquet")
    assert sorted(set(runs["sensing.coverage"])) == [0.02, 0.3]
    # Wider disks see more targets: fewer missed, for both policies and both runs.
    missed = runs.groupby("sensing.coverage")["mean_missed"].mean()
    assert missed[0.3] < missed[0.02]


@pytest.mark.parametrize("policy", ["aoi", "random"])
def test_a_track_reported_by_one_polled_node_and_lost_by_another_goes_on(policy):
    """Coverage that moves: when one polled node lost a track and another polled node reports
    it, the FC keeps the track (fused, its peak age recorded); it is not retired and started
    again in the same period. Every track active in t − 1 and fused in t has its peak."""
    sc = Scenario(n_cpi=3000, track_timeout=3, **{"layout.kind": "uniform", "sensing.kind": "disk"})
    res = simulate(sc, policy, seed=0)
    tr, pk = res.tracks, res.peaks
    before = set(zip(tr["t"] + 1, tr["track_id"], strict=True))
    going_on = [(t, j) for t, j in zip(tr["t"], tr["track_id"], strict=True) if (t, j) in before]
    fused = {(t, j) for (t, j), a in zip(going_on, tr.set_index(["t", "track_id"]).loc[going_on,
             "age"], strict=True) if a == 1.0}  # fmt: skip
    peaks = set(zip(pk["t"], pk["track_id"], strict=True))
    assert len(fused) > 1000
    assert fused <= peaks, sorted(fused - peaks)[:5]


def test_components_that_claim_what_they_cannot_give_are_one_line():
    from crnsim.errors import UserCodeError

    with pytest.raises(ConfigError, match=r"^field 'noise.kind': .*per_measurement"):
        Scenario(noise="tests.components_user:PerMeasurement")
    sc = Scenario(n_cpi=50, layout="tests.components_user:NoWhere", noise="range:reference=100")
    with pytest.raises(UserCodeError, match=r"NoWhere.positions returned None, but has_pos"):
        simulate(sc, "aoi", 0)


def test_a_policy_cannot_move_the_nodes_and_the_env_refuses_the_range_weight():
    from crnsim.policies import AoI

    seen = []

    class Peek(AoI):
        def kernels(self, setting):
            seen.append(setting.node_positions)
            return super().kernels(setting)

    sc = Scenario(n_cpi=60, **DISK)
    simulate(sc, Peek(weight="range"), 0)
    assert not seen[0].flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        seen[0][0, 0] += 300.0
    pytest.importorskip("gymnasium")
    from crnsim.envs import PolicyAgent

    with pytest.raises(ConfigError, match=r"needs node and track positions"):
        PolicyAgent("aoi:weight=range", sc)


@pytest.mark.parametrize(
    "kw",
    [
        {"sensing": "disk", "noise": "range"},
        {"sensing": "disk:coverage=0.2", "noise": "range:reference=50"},
        {"noise": "range:reference=100"},
    ],
)
def test_the_typical_range_variance_is_the_mean_over_where_targets_are_seen(kw):
    """info-gain's prior: (σ₀²/r²)·E[d²] over a disk's targets, or between two points
    uniform in the square; checked by Monte Carlo (the floor d_min is negligible)."""
    from crnsim.model.sections import typical_variance

    sc = Scenario(layout="uniform", **kw)
    comps, rng = sc.components, np.random.default_rng(0)
    nz, n = comps.noise, 400_000
    if "disk" in kw.get("sensing", ""):
        d2 = (comps.sensing.radius(1000.0) * np.sqrt(rng.random(n))) ** 2
        r = nz.reference or comps.sensing.radius(1000.0)
    else:
        d2 = ((rng.random((n, 2)) - rng.random((n, 2))) * 1000.0) ** 2
        d2, r = d2.sum(axis=1), nz.reference
    want = (nz.sigma0**2 / r**2 * np.maximum(d2, nz.min_range**2)).mean()
    assert typical_variance(comps) == pytest.approx(want, rel=0.01)


def test_crnsim_run_says_which_components_are_not_the_papers(tmp_path):
    from typer.testing import CliRunner

    from crnsim.cli import app

    toml = tmp_path / "disk.toml"
    toml.write_text('[layout]\nkind = "uniform"\n[sensing]\nkind = "disk"\ncoverage = 0.2\n')
    res = CliRunner().invoke(app, ["run", "--config", str(toml), "--n-cpi", "60"])
    assert res.exit_code == 0, res.output
    assert "components: layout uniform, sensing disk:coverage=0.2\n" in res.output
    plain = CliRunner().invoke(app, ["run", "--n-cpi", "60"])
    assert plain.exit_code == 0 and "components:" not in plain.output
