"""The node stage equals a literal, CPI-by-CPI reference (tests/literal_nodes.py).

The reference shares no code with crnsim: it takes the ground truth (checked against its own
literal reference in test_targets.py), rebuilds the update schedule and the noise stream from
the seed as docs/model.md's "Streams" says, and runs one Python object per node track with the
textbook 4×4 filter. The engine's node stage is compared with it through everything a run
exposes: the tracks' lives, the interesting CPIs, each node's last event at each update period,
the snapshots (state and covariance), the traced measurements and node tracks, the variances the
FC receives under both ``report_variance`` options, and the flags of Algorithm 1.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from crnsim.nodes import NEVER
from crnsim.scenario import Scenario
from crnsim.simulation import simulate, simulate_network, streams
from tests.literal_nodes import algorithm1_flags, literal_nodes, stream, update_schedule

#: Relative tolerance of the filter's numbers: the engine runs the exact factored filter
#: (crnsim/kalman.py), the reference the 4×4 one, so they agree to rounding, not bit for bit.
RTOL = 1e-9

SCENARIOS = {
    "default": {},
    "timeout-update": {"timeout_unit": "update", "track_timeout": 2},
    "report-filter": {"report_variance": "filter"},
    # Many turns in a small region with a large q: a fifth of the updates have an innovation
    # over d_I (a thirtieth by default), and 70% of the CPIs are interesting; a longer
    # timeout and a shorter hold.
    "agile": {
        "turn_prob": 0.2,
        "region_size": 100.0,
        "process_noise": 3.0,
        "speed_max": 8.0,
        "track_timeout": 5,
        "flag_hold": 3,
    },
    "dt": {"dt": 0.4, "process_noise": 0.5, "update_prob": 0.4, "flag_hold": 6},
}


class Recorder:
    """Selects C nodes at random and keeps every period's selection and reports."""

    name = "recorder"

    def __init__(self) -> None:
        self.selected: list[list[int]] = []
        self.reports: list[list[tuple[int, int, float]]] = []

    def select(self, view, rng):
        picked = rng.permutation(view.n_nodes)[: view.capacity]
        self.selected.append([int(k) for k in picked])
        return picked

    def observe(self, reports) -> None:
        self.reports.append(
            sorted(
                (int(k), int(j), float(v))
                for k, j, v in zip(reports.node, reports.track_id, reports.variance, strict=True)
            )
        )


def close(got, want, scale: float) -> bool:
    """|got − want| ≤ RTOL · max(|want|, scale), element by element."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return bool(np.all(np.abs(got - want) <= RTOL * np.maximum(np.abs(want), scale)))


def reference(sc: Scenario, seed: int, truth):
    table = truth.truth_table()
    positions = {
        (int(c), int(j)): (float(x), float(y))
        for c, j, x, y in table[["cpi", "target_id", "x", "y"]].itertuples(index=False)
    }
    return literal_nodes(
        sc,
        positions,
        truth.visible,
        truth.variance,
        update_schedule(sc, seed),
        stream(seed, "noise"),
    )


@functools.cache
def literal_run(name: str, seed: int):
    """The scenario and the reference's run of it, shared by the two tests below (the
    reference, Python CPI by CPI, is most of their time): from the truth of an unblocked
    run, so the node stage's blocks are checked against it too."""
    sc = Scenario(**{"n_cpi": 200, **SCENARIOS[name]})
    truth, _ = simulate_network(sc, streams(seed))
    return sc, reference(sc, seed, truth)


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_node_stage_equals_a_literal_reference(name, seed):
    sc, ref = literal_run(name, seed)
    _, hist = simulate_network(sc, streams(seed), block_cpis=23)
    pos_scale = sc.region_size + sc.speed_max * sc.dt * sc.n_cpi  # where positions can reach

    # Track lives, in the engine's numbering (the order of initiation).
    lives = [(t.node, t.target, t.sigma, t.started, t.last_measured, t.retired) for t in ref.tracks]
    got = list(
        zip(
            hist.node.tolist(),
            hist.target.tolist(),
            hist.variance.tolist(),
            hist.started.tolist(),
            hist.last_measured.tolist(),
            hist.retired.tolist(),
            strict=True,
        )
    )
    assert got == lives
    assert sum(t.retired < sc.n_cpi for t in ref.tracks) > 5  # the timeout did retire tracks

    # Interesting CPIs, and each node's last one at every update period.
    np.testing.assert_array_equal(hist.interesting, np.array(ref.interesting))
    assert hist.update_cpis.tolist() == ref.update_cpis
    want_last = [[NEVER if v is None else v for v in row] for row in ref.last_event]
    assert hist.last_event.tolist() == want_last

    # Snapshots: the held tracks, their states and full covariances (B ⊗ I₂ against 4×4).
    assert len(ref.snapshots) == hist.update_cpis.size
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
        b = hist.snap_cov[rows]
        full = np.einsum("nab,ij->naibj", b[:, [[0, 1], [1, 2]]], np.eye(2)).reshape(-1, 4, 4)
        want = np.array([r.p for r in reports])
        assert close(full, want, float(np.abs(want).max()) * 1e-3), i


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_traced_runs_equal_the_literal_reference(name, seed):
    """A run with trace=True: its measurements (bit for bit: the same noise in the same
    order), node tracks, the reports the FC receives and the flags."""
    sc, ref = literal_run(name, seed)
    policy = Recorder()
    res = simulate(sc, policy, seed, trace=True)
    tr = res.trace
    assert tr is not None

    meas = tr["measurements"]
    keys = list(zip(meas.cpi.tolist(), meas.node.tolist(), meas.target_id.tolist(), strict=True))
    assert keys == sorted(ref.measured)
    got = list(zip(meas.zx.tolist(), meas.zy.tolist(), meas.variance.tolist(), strict=True))
    assert got == [ref.measured[k] for k in keys]

    nt = tr["node_tracks"]
    keys = list(zip(nt.cpi.tolist(), nt.node.tolist(), nt.target_id.tolist(), strict=True))
    assert keys == sorted(ref.after)
    want = np.array([ref.after[k][0] for k in keys])
    pos_scale = sc.region_size + sc.speed_max * sc.dt * sc.n_cpi
    assert close(nt[["x", "y"]].to_numpy(), want[:, :2], pos_scale)
    assert close(nt[["vx", "vy"]].to_numpy(), want[:, 2:], sc.speed_max)
    innov = np.array([ref.after[k][2] for k in keys])
    np.testing.assert_array_equal(np.isnan(nt.innovation.to_numpy()), np.isnan(innov))
    ok = ~np.isnan(innov)
    assert ok.sum() > 100
    assert close(nt.innovation.to_numpy()[ok], innov[ok], 1.0)

    # What the FC receives from the selected nodes: every track each holds, with the
    # variance of the scenario's report_variance.
    assert len(policy.reports) == len(ref.snapshots) == len(policy.selected)
    for i, (reports, chosen) in enumerate(zip(ref.snapshots, policy.selected, strict=True)):
        want_rows = sorted(
            (r.node, r.target, r.variance(sc.report_variance)) for r in reports if r.node in chosen
        )
        got_rows = policy.reports[i]
        assert [g[:2] for g in got_rows] == [w[:2] for w in want_rows], i
        if sc.report_variance == "measurement":
            assert [g[2] for g in got_rows] == [w[2] for w in want_rows], i
        elif got_rows:
            assert close([g[2] for g in got_rows], [w[2] for w in want_rows], 1e-12), i

    # Algorithm 1 on the reference's interesting CPIs and the run's selections: the traced
    # flags after every CPI, and the availability the FC polled at every update period.
    selected_after = dict(zip(ref.update_cpis, policy.selected, strict=True))
    flags = np.array(algorithm1_flags(ref.interesting, selected_after, sc.flag_hold))
    fl = tr["flags"]
    got_flags = np.zeros_like(flags)
    got_flags[fl.cpi, fl.node] = fl.flag
    np.testing.assert_array_equal(got_flags, flags)
    available = [sorted(k for k in range(sc.n_nodes) if flags[u, k]) for u in ref.update_cpis]
    assert [sorted(a) for a in res.periods.available] == available
    assert 0 < flags.mean() < 1
