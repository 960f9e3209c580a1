"""The fusion center on a handcrafted history, every number checked by hand."""

from dataclasses import dataclass

import numpy as np
import pytest

from crnsim.engine.loop import FCRun
from crnsim.node_history import NodeHistory
from crnsim.nodes import NodeBlock, NodeTracks
from crnsim.policies.base import NOT_VISIBLE, UNKNOWN, VISIBLE
from crnsim.scenario import Scenario


class Scripted:
    """Selects the given nodes in turn."""

    def __init__(self, picks):
        self.picks = list(picks)
        self.views = []

    def select(self, view, rng):
        self.views.append(view)
        return np.array(self.picks[view.t - 1])


def history():
    # Tracks: 0 = node 0 on target 0, 1 = node 0 on target 1, 2 = node 1 on target 1.
    # Update periods after CPIs 0, 4, 6, 10; node 0 has retired its track of target 0
    # by the last one. Every node had an event at every update CPI: all are available.
    snaps = [[0, 1, 2], [0, 1, 2], [0, 1, 2], [1, 2]]
    track = np.concatenate(snaps)
    offsets = np.concatenate(([0], np.cumsum([len(s) for s in snaps])))
    pos = np.array([[10.0 * (i + 1), float(t)] for i, t in enumerate(track)])
    update_cpis = np.array([0, 4, 6, 10])
    return NodeHistory(
        node=np.array([0, 0, 1]),
        target=np.array([0, 1, 1]),
        variance=np.array([0.5, 2.0, 4.0]),
        started=np.zeros(3, dtype=np.intp),
        last_measured=np.array([7, 10, 10]),
        retired=np.array([10, 11, 11]),
        interesting=np.zeros((11, 3), dtype=bool),
        update_cpis=update_cpis,
        last_event=np.repeat(update_cpis[:, None], 3, axis=1),
        snapshot_offsets=offsets,
        snap_track=track,
        snap_pos=pos,
        snap_vel=np.ones((track.size, 2)),
        snap_cov=np.tile([1.0, 0.0, 1.0], (track.size, 1)),
        snap_var=np.array([0.5, 2.0, 4.0])[track],
        visit_offsets=np.arange(4),
        visit_start=np.zeros(3, dtype=np.intp),
        visit_end=np.array([7, 10, 10]),
    )


@dataclass
class Period:
    active_ids: list
    ages: list
    peak_ids: list
    peak_ages: list
    n_started: int
    n_retired: int


def run(picks, h=None, n_nodes=2, capacity=1, **kw):
    """The engine's fusion center on the handcrafted history, period by period."""
    sc = Scenario(n_nodes=n_nodes, capacity=capacity, **kw)
    h = h or history()
    pol = Scripted(picks)
    tracks = NodeTracks(
        h.node, h.target, h.variance, h.started, h.last_measured, h.retired,
        h.visit_offsets, h.visit_start, h.visit_end,
    )  # fmt: skip
    block = NodeBlock(
        0,
        11,
        0,
        h.update_cpis,
        h.last_event[:, :n_nodes],
        h.snapshot_offsets,
        h.snap_track,
        np.column_stack((h.snap_pos, h.snap_vel)),
        h.snap_cov,
        h.snap_var,
        h.interesting[:, :n_nodes],
    )
    n_periods = len(picks)
    run = FCRun(sc, pol, np.random.default_rng(0), tracks, 2, h.update_cpis.size)
    sub = NodeBlock(**{**block.__dict__, "update_cpis": h.update_cpis[:n_periods]})
    run.advance(sub)
    rec = run.finish()
    used_t, used_p = rec.used
    periods = []
    for i in range(n_periods):
        rows = np.flatnonzero(rec.track_period[:used_t] == i)
        peaks = np.flatnonzero(rec.peak_period[:used_p] == i)
        periods.append(
            Period(
                rec.track_id[rows].tolist(),
                rec.track_age[rows].tolist(),
                rec.peak_id[peaks].tolist(),
                rec.peak_age[peaks].tolist(),
                int(rec.counts[i, 1]),
                int(rec.counts[i, 2]),
            )
        )
    return run.fc, periods, pol


@pytest.mark.slow
def test_ages_peaks_retirement_and_table():
    fc, ups, pol = run([[0], [1], [1], [0]])
    ages = [dict(zip(u.active_ids, u.ages, strict=True)) for u in ups]
    # t=1: node 0 reports targets 0 and 1, both new (age 1, no peak).
    # t=2, 3: node 1 reports target 1 only: it resets (peak = the age it had, 1), 0 ages.
    # t=4: node 0 no longer reports target 0, which it reported before: retired.
    assert ages == [{0: 1, 1: 1}, {0: 2, 1: 1}, {0: 3, 1: 1}, {1: 1}]
    assert [u.peak_ids for u in ups] == [[], [1], [1], [1]]
    assert [u.peak_ages for u in ups] == [[], [1.0], [1.0], [1.0]]
    assert [u.n_retired for u in ups] == [0, 0, 0, 1] and ups[0].n_started == 2
    # The table the policy saw at t=3: node 0 sees both, node 1 sees 1 and not 0.
    v = pol.views[2]
    assert v.track_ids.tolist() == [0, 1]
    assert v.visibility.tolist() == [[VISIBLE, VISIBLE], [NOT_VISIBLE, VISIBLE]]
    np.testing.assert_array_equal(v.variances, [[0.5, 2.0], [np.nan, 4.0]])
    assert pol.views[0].visibility.shape == (2, 0)
    assert pol.views[1].visibility.tolist() == [[VISIBLE, VISIBLE], [UNKNOWN, UNKNOWN]]
    # Held between updates: target 0 keeps node 0's report from t=1 (row 0 of snapshot 1).
    np.testing.assert_array_equal(fc.state[0, :2], [10.0, 0.0])


def test_ages_in_cpis_and_prediction():
    fc, ups, _ = run([[0], [1], [1], [0]], age_unit="cpi", between_updates="predict")
    # Target 0 is not updated after CPI 0: ages 1, 1 + 4, 5 + 2 CPIs; predicted at 1 m/CPI.
    assert [dict(zip(u.active_ids, u.ages, strict=True)).get(0) for u in ups] == [
        1,
        5,
        7,
        None,
    ]
    np.testing.assert_allclose(ups[2].ages, [7.0, 1.0])
    # Fused at (10, 0) with velocity (1, 1) after CPI 0, then predicted 4 + 2 CPIs.
    np.testing.assert_allclose(fc.state[0, :2], [16.0, 6.0])


def test_two_selected_nodes_are_averaged():
    fc, _, _ = run([[0, 1]], capacity=2)
    # Target 1 is reported by rows 1 (x = 20) and 2 (x = 30): the mean is 25.
    np.testing.assert_allclose(fc.state[1, :2], [25.0, 1.5])
    # Both tracks are new this period, so node 1's not reporting target 0 leaves it UNKNOWN.
    assert fc.visibility[:2].T.tolist() == [[VISIBLE, VISIBLE], [UNKNOWN, VISIBLE]]


def test_a_track_started_by_another_node_stays_unknown():
    h = history()
    h = NodeHistory(**{**h.__dict__, "node": np.array([0, 0, 2])})
    fc, _, _ = run([[0, 1]], h=h, n_nodes=3, capacity=2)
    # Node 1 reported nothing, but both tracks are new this period: still UNKNOWN (step 5
    # comes before step 7).
    assert fc.visibility[:2, 1].tolist() == [UNKNOWN, UNKNOWN]


@pytest.mark.parametrize("rule", ["information", "covariance-intersection"])
def test_equal_covariances_fuse_to_the_mean_under_every_rule(rule):
    fc, _, _ = run([[0, 1]], capacity=2, fusion=rule)
    np.testing.assert_allclose(fc.state[1, :2], [25.0, 1.5])
