"""Each compiled step of the fusion center's ``apply`` (steps 3-8) on a handcrafted state,
every number worked out by hand. ``apply`` is these steps in sequence; the stored digests
(test_digests.py) and the by-hand history (test_fusion_center_by_hand.py) check the whole."""

from __future__ import annotations

import numpy as np
import pytest

from crnsim import fusion_center as fcm
from crnsim.codes import NOT_VISIBLE, UNKNOWN, VISIBLE
from crnsim.engine.loop import Snapshots
from crnsim.scenario import Scenario

M, N_IDS = 3, 6
#: Node tracks: (node, target, σ) of tracks 0..3; period 0's snapshot holds all four.
NODE_OF, TARGET_OF = np.array([0, 0, 1, 2]), np.array([0, 1, 1, 2])
SIGMA_OF = np.array([0.5, 2.0, 4.0, 8.0])


def snapshots(rows=(0, 1, 2, 3)) -> Snapshots:
    rows = np.asarray(rows, dtype=np.intp)
    state = np.array([[10.0 * (t + 1), t, 1.0, -1.0] for t in rows])
    cov = np.array([[1.0 + t, 0.0, 1.0] for t in rows])
    return Snapshots(np.array([7]), np.zeros((1, M), dtype=np.intp),
                     np.array([0, rows.size]), rows, state, cov, SIGMA_OF[rows], NODE_OF,
                     TARGET_OF, np.array([M], dtype=np.intp))  # fmt: skip


def params(**kw) -> np.ndarray:
    return fcm.fc_params(Scenario(n_nodes=M, capacity=1, **kw))


def test_lower_flags_marks_k_and_records_it():
    fc = fcm.new_state(M, N_IDS)
    fc.chosen[:] = True  # last period's marks must go
    out = np.full(2, -1, dtype=np.intp)
    fcm.lower_flags(fc, np.array([2, 0]), 7, out)
    assert fc.chosen.tolist() == [True, False, True]
    assert fc.last_selected.tolist() == [7, -1, 7] and out.tolist() == [2, 0]


def test_report_rows_are_the_selected_nodes_tracks_in_snapshot_order():
    fc, sn = fcm.new_state(M, N_IDS), snapshots((3, 2, 1, 0))
    fc.chosen[[0, 2]] = True
    rows = np.empty(4, dtype=np.intp)
    n = fcm.report_rows(fc, sn, 0, rows)
    assert rows[:n].tolist() == [0, 2, 3]  # tracks 3 (node 2), 1 and 0 (node 0)
    assert sorted(zip(*np.nonzero(fc.reported), strict=True)) == [(0, 0), (1, 0), (2, 2)]
    fcm.clear_reported(fc, sn, rows, n)
    assert not fc.reported.any()


def test_retire_drops_a_visible_track_no_longer_reported_by_a_selected_node():
    fc = fcm.new_state(M, N_IDS)
    fc.ids[:3], fc.counters[0] = [0, 1, 3], 3
    fc.active[[0, 1, 3]] = True
    fc.visibility[0, 0], fc.variances[0, 0] = VISIBLE, 0.5  # node 0 saw 0: not reported now
    fc.visibility[0, 2] = NOT_VISIBLE
    fc.visibility[1, 1] = VISIBLE  # node 1 saw 1, but node 1 is not selected: kept
    fc.visibility[3, 0], fc.reported[3, 0] = VISIBLE, True  # reported again: kept
    assert fcm.retire(fc, np.array([0])) == (2, 1)
    assert fc.ids[:2].tolist() == [1, 3] and fc.closed.tolist() == [1, 0, 0, 0, 0, 0]
    assert not fc.active[0] and fc.active[1] and fc.active[3]
    assert (fc.visibility[0] == UNKNOWN).all() and np.isnan(fc.variances[0]).all()
    assert fc.was_active.tolist() == [0, 1, 0, 1, 0, 0]


def test_group_reports_reopens_retired_tracks_and_orders_groups_by_id():
    fc, sn = fcm.new_state(M, N_IDS), snapshots((3, 0, 2, 1))
    fc.closed[0] = True  # retired before: reported again, it starts anew
    rows = np.array([0, 1, 2, 3], dtype=np.intp)  # targets 2, 0 (retired), 1, 1
    n_kept, gid = fcm.group_reports(fc, sn, rows, 4)
    assert n_kept == 4 and rows.tolist() == [0, 1, 2, 3] and gid.tolist() == [0, 1, 2]
    assert fc.scratch_ids[0] == 0 and fc.scratch_ids[1] == 1 and fc.scratch_ids[2] == 2
    assert fc.fused.tolist() == [1, 1, 1, 0, 0, 0] and not fc.closed.any()


@pytest.mark.parametrize(
    ("report_variance", "expected"),
    [("measurement", [8.0, 4.0, 2.0]), ("filter", [4.0, 3.0, 2.0])],
)
def test_fill_reports_gives_node_id_and_the_variance_chosen(report_variance, expected):
    sn = snapshots((3, 2, 1))
    rep = fcm.new_reports(3)
    fcm.fill_reports(params(report_variance=report_variance), sn, np.array([0, 1, 2]), 3, rep)
    assert rep.node.tolist() == [2, 1, 0] and rep.track_id.tolist() == [2, 1, 1]
    assert rep.variance.tolist() == expected  # σ of tracks 3, 2, 1; or cov[row, 0] = 1 + t


@pytest.mark.parametrize("rule", ["mean", "information", "covariance-intersection"])
def test_fuse_reports_keeps_a_lone_report_and_means_equal_ones(rule):
    fc = fcm.new_state(M, N_IDS)
    sn = snapshots((1, 2, 3))
    sn = sn._replace(cov=np.tile([2.0, 0.0, 1.0], (3, 1)))  # equal covariances
    fc.scratch_ids[1], fc.scratch_ids[2] = 0, 1  # groups: id 1 (rows 0, 1), id 2 (row 2)
    f_state, f_cov = fcm.fuse_reports(fc, params(fusion=rule), sn, np.array([0, 1, 2]), 3,
                                      np.array([1, 2]))  # fmt: skip
    assert f_state[1].tolist() == sn.state[2].tolist()  # a lone report: itself
    np.testing.assert_allclose(f_state[0], (sn.state[0] + sn.state[1]) / 2, rtol=1e-15)
    assert f_cov[1].tolist() == [2.0, 0.0, 1.0]


def test_store_fused_records_peaks_of_known_tracks_and_starts_new_ones():
    fc = fcm.new_state(M, N_IDS)
    rec = fcm.new_record(4, 1, M, 16)
    rec.used[1] = 2  # two peaks already recorded
    fc.was_active[1], fc.age[1] = True, 5.0
    f_state, f_cov = np.arange(8.0).reshape(2, 4), np.array([[1.0, 0.5, 2.0], [3.0, 0.0, 4.0]])
    assert fcm.store_fused(fc, np.array([1, 4]), f_state, f_cov, 9, 3, rec) == 1
    assert fc.state[1].tolist() == [0, 1, 2, 3] and fc.state[4].tolist() == [4, 5, 6, 7]
    assert fc.cov[4].tolist() == [3.0, 0.0, 4.0] and fc.cov_cpi[[1, 4]].tolist() == [9, 9]
    assert (rec.peak_period[2], rec.peak_id[2], rec.peak_age[2], rec.used[1]) == (3, 1, 5.0, 3)
    assert fc.active[4] and not fc.active[1]  # 1 was active already (its flag is not ours)


def test_update_table_writes_not_visible_then_visible():
    fc = fcm.new_state(M, N_IDS)
    fc.ids[:2] = [1, 3]
    rep = fcm.new_reports(2)
    rep.node[0], rep.track_id[0], rep.variance[0] = 0, 1, 2.5
    rep.node[1], rep.track_id[1], rep.variance[1] = 0, 5, 7.0  # a new track
    fcm.update_table(fc, np.array([0]), 2, rep, 2)
    assert fc.visibility[:, 0].tolist() == [UNKNOWN, VISIBLE, UNKNOWN, NOT_VISIBLE, UNKNOWN,
                                            VISIBLE]  # fmt: skip
    assert fc.variances[1, 0] == 2.5 and fc.variances[5, 0] == 7.0
    assert np.isnan(fc.variances[3, 0]) and (fc.visibility[:, 1:] == UNKNOWN).all()


def test_merge_active_merges_known_and_started_ids_ascending():
    fc = fcm.new_state(M, 8)
    fc.ids[:2] = [1, 5]
    fc.was_active[5] = True  # 5 was fused this period but is known; 0 and 3 start
    assert fcm.merge_active(fc, 2, 2, np.array([0, 3, 5])) == 4
    assert fc.ids[:4].tolist() == [0, 1, 3, 5] and fc.counters[0] == 4


@pytest.mark.parametrize(
    ("age_unit", "predict", "age"),
    [("update", "hold", 4.0), ("cpi", "hold", 6.0), ("cpi", "predict", 6.0)],
)
def test_advance_ages_resets_fused_and_grows_the_others(age_unit, predict, age):
    fc = fcm.new_state(M, N_IDS)
    rec = fcm.new_record(4, 1, M, 16)
    fc.ids[:2], fc.fused[2] = [2, 4], True
    fc.age[[2, 4]] = [7.0, 3.0]
    fc.state[4] = [100.0, 50.0, 2.0, -1.0]
    fcm.advance_ages(fc, params(age_unit=age_unit, between_updates=predict), 2, 3, 9, 1, rec)
    assert fc.age[2] == 1.0 and fc.age[4] == age  # + 1 per update, or + the 3 CPIs elapsed
    dt = Scenario().dt
    moved = [100.0 + 3 * 2.0 * dt, 50.0 - 3 * dt] if predict == "predict" else [100.0, 50.0]
    np.testing.assert_allclose(fc.state[4, :2], moved, rtol=1e-15)
    assert rec.track_period[:2].tolist() == [1, 1] and rec.track_id[:2].tolist() == [2, 4]
    assert rec.track_age[:2].tolist() == [1.0, age] and rec.used[0] == 2
    assert rec.track_pos[1].tolist() == fc.state[4, :2].tolist()
