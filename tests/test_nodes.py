import numpy as np
import pytest

from crnsim.node_history import simulate_nodes
from crnsim.scenario import Scenario
from crnsim.simulation import streams
from crnsim.targets import simulate_targets
from tests.reference import textbook_filter


def network(seed=0, trace=True, **kw):
    sc = Scenario(**{"n_cpi": 300, **kw})
    rng = streams(seed)
    truth = simulate_targets(sc, rng["scene"])
    is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
    return sc, truth, is_update, simulate_nodes(sc, truth, is_update, rng["noise"], trace=trace)


@pytest.mark.parametrize("kw", [{}, {"timeout_unit": "update"}, {"process_noise": 0.0, "dt": 0.5}])
@pytest.mark.slow
def test_every_track_matches_the_textbook_filter(kw):
    sc, _truth, _, h = network(1, **kw)
    meas = h.trace["measurements"]
    tracks = h.trace["node_tracks"]
    checked = 0
    for (k, j), g in tracks.groupby(["node", "target_id"]):
        z = meas[(meas.node == k) & (meas.target_id == j)].sort_values("cpi")
        zs = z[["zx", "zy"]].to_numpy()
        n_coast = len(g) - len(zs)
        states, _, innov = textbook_filter(zs, float(z.variance.iloc[0]), n_coast, sc)
        np.testing.assert_allclose(
            g[["x", "y", "vx", "vy"]].to_numpy(), np.array(states), atol=1e-8
        )
        np.testing.assert_allclose(g["innovation"].to_numpy(), innov, atol=1e-8)
        assert np.all(np.diff(g.cpi) == 1)
        checked += 1
    assert checked > 20


def test_track_lives_follow_the_timeout():
    sc, truth, _is_update, h = network(2, n_cpi=1500)
    dead = h.last_measured < sc.n_cpi - 1
    # τ = 3 CPIs: missed in l+1, l+2, l+3, retired in CPI l + 3.
    np.testing.assert_array_equal(h.retired[dead], np.minimum(h.last_measured[dead] + 3, sc.n_cpi))
    np.testing.assert_array_equal(h.started, truth.first[h.target])
    np.testing.assert_array_equal(h.last_measured, truth.last[h.target])
    assert (h.retired[~dead] == sc.n_cpi).all()


def test_timeout_in_update_periods():
    sc, _truth, is_update, h = network(3, n_cpi=1500, timeout_unit="update")
    for p in np.flatnonzero(h.retired < sc.n_cpi)[:50]:
        lm, r = h.last_measured[p], h.retired[p]
        # Update periods after CPIs lm+1 … r-1 (the one right after lm saw the measurement).
        assert is_update[lm + 1 : r].sum() == sc.track_timeout
        assert is_update[r - 1]


def test_measurements_only_of_visible_live_targets():
    _sc, truth, _, h = network(4)
    meas = h.trace["measurements"]
    assert truth.visible[meas.target_id, meas.node].all()
    assert truth.alive_at(meas.target_id.to_numpy(), 0).shape == (len(meas),)
    live = (truth.first[meas.target_id] <= meas.cpi) & (meas.cpi <= truth.last[meas.target_id])
    assert live.all()


def test_interesting_cpis_from_events():
    sc, _truth, _, h = network(5, n_cpi=600)
    tracks = h.trace["node_tracks"]
    expected = np.zeros_like(h.interesting)
    big = tracks[tracks.innovation >= sc.flag_threshold]
    expected[big.cpi, big.node] = True
    expected[h.started, h.node] = True
    gone = h.retired < sc.n_cpi
    expected[h.retired[gone], h.node[gone]] = True
    np.testing.assert_array_equal(h.interesting, expected)
    assert 0 < h.interesting.mean() < 1


def test_snapshots_hold_the_tracks_held_at_each_update():
    _sc, _truth, _is_update, h = network(6)
    tracks = h.trace["node_tracks"]
    for i, cpi in enumerate(h.update_cpis[:30]):
        rows = h.snapshot(i)
        got = sorted(zip(h.node[h.snap_track[rows]], h.target[h.snap_track[rows]], strict=True))
        at = tracks[tracks.cpi == cpi]
        assert got == sorted(zip(at.node, at.target_id, strict=True))
        np.testing.assert_array_equal(np.sort(h.snap_pos[rows, 0]), np.sort(at.x.to_numpy()))
