"""The AoI weight by range (``aoi:weight=range``): F_kj = I_j / r̂_kj^b, r̂_kj the distance
from the FC's estimate of track j to node k, the authors' journal code's weight.

Checked against a numpy formula written here from the definition, the compiled path against
the Python driver for every branch of the weight (visible, not visible, unknown; the floor
of r̂), and refused in one line on a network without node positions."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.cli import app
from crnsim.policies import resolve
from crnsim.policies.aoi import RANGE_MIN, aoi_weights
from crnsim.policies.base import NOT_VISIBLE, UNKNOWN, VISIBLE, make_view, random_view
from tests.digests import as_python_policy

DISK = {"layout": "uniform", "sensing": "disk:coverage=0.3"}
TABLES = ("periods", "errors", "peaks", "nodes")


def positioned_view(seed: int, *, on_top: bool = False):
    """A random view with node and track positions; ``on_top`` puts track 0 on node 0."""
    rng = np.random.default_rng(seed)
    v = random_view(rng, n_nodes=7, n_tracks=9, capacity=3)
    nodes = rng.uniform(0.0, 1000.0, (7, 2))
    tracks = rng.uniform(0.0, 1000.0, (9, 2))
    if on_top:
        tracks[0] = nodes[0] + 0.25  # 0.35 m away: under the floor
    vis = np.array(v.visibility)
    vis[0, 0] = VISIBLE
    return make_view(
        t=v.t, cpi=v.cpi, capacity=v.capacity, available=np.array(v.available),
        track_ids=np.array(v.track_ids), ages=np.array(v.ages), visibility=vis,
        variances=np.where(vis == VISIBLE, np.array(v.variances), np.nan), scenario=v.scenario,
        track_variance=np.array(v.track_variance), node_positions=nodes,
        track_positions=tracks,
    )  # fmt: skip


@pytest.mark.parametrize("on_top", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_the_weights_are_the_definition(seed, on_top):
    v = positioned_view(seed, on_top=on_top)
    alpha, beta, gamma, b = 0.1, 0.5, -0.2, 0.5
    w, nw = aoi_weights(
        v, index="age-squared", quality=b, alpha=alpha, beta=beta, gamma=gamma, weight="range"
    )
    # The definition, by hand: h_j² / max(|x̂_j − n_k|, 1 m)^b if believed seen, γ if
    # believed not, β if unknown; × α for an unavailable node.
    d = np.linalg.norm(v.track_positions[None, :, :] - v.node_positions[:, None, :], axis=2)
    d = np.maximum(d, 1.0)
    f = np.where(
        v.visibility == VISIBLE,
        v.ages[None, :] ** 2 / d**b,
        np.where(v.visibility == NOT_VISIBLE, gamma, beta),
    )
    scale = np.where(v.available, 1.0, alpha)
    np.testing.assert_allclose(w, scale[:, None] * f, rtol=1e-12)
    np.testing.assert_array_equal(nw, scale)
    assert (v.visibility == UNKNOWN).any() and (v.visibility == NOT_VISIBLE).any()
    if on_top:
        assert w[0, 0] == scale[0] * v.ages[0] ** 2 / RANGE_MIN**b
    # The variances do not enter: the σ weight differs where a node is believed to see.
    w_sigma, _ = aoi_weights(v, index="age-squared", quality=b, alpha=alpha, beta=beta, gamma=gamma)
    seen = v.visibility == VISIBLE
    assert not np.allclose(w[seen], w_sigma[seen])
    np.testing.assert_array_equal(w[~seen], w_sigma[~seen])


@pytest.mark.parametrize(
    "spec",
    [
        "aoi:weight=range",
        "aoi-journal:weight=range",
        "aoi:weight=range,method=hungarian,index=whittle,quality=1",
    ],
)
@pytest.mark.parametrize(
    "options", [DISK, {**DISK, "noise": "range", "between_updates": "predict"}]
)
def test_compiled_equals_the_python_driver(spec, options):
    sc = Scenario(n_cpi=400, **options)
    for seed in (0, 1):
        compiled = crnsim.simulate(sc, spec, seed=seed)
        python = crnsim.simulate(sc, as_python_policy(resolve(spec)), seed=seed)
        for name in TABLES:
            got, want = getattr(compiled, name), getattr(python, name)
            assert got.equals(want), (spec, seed, name)


class Recorder(crnsim.policies.AoI):
    """aoi:weight=range through the Python driver, keeping each view's positions."""

    def __init__(self) -> None:
        super().__init__(weight="range")
        self.seen: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def select(self, view, rng):
        self.seen.append(
            (view.t, view.track_ids.copy(), view.track_positions.copy(), view.node_positions)
        )
        return super().select(view, rng)


def test_the_view_holds_the_fcs_estimates_and_the_layouts_nodes():
    sc = Scenario(n_cpi=300, **DISK)
    pol = Recorder()
    res = crnsim.simulate(sc, pol, seed=3, trace=True)
    layout = res.trace["layout"][["x", "y"]].to_numpy()
    est = res.tracks.set_index(["t", "track_id"])[["x", "y"]]
    checked = 0
    for t, ids, tracks, nodes in pol.seen:
        np.testing.assert_array_equal(nodes, layout)
        if t == 1:
            assert ids.size == 0
            continue
        # held between updates: the estimate at the start of t is the one after t − 1
        want = est.loc[[(t - 1, j) for j in ids]].to_numpy()
        np.testing.assert_array_equal(tracks, want)
        checked += ids.size
    assert checked > 500


def test_the_range_weight_changes_the_choice():
    sc = Scenario(n_cpi=600, **DISK)
    by_range = crnsim.simulate(sc, "aoi-journal:weight=range", seed=2)
    by_sigma = crnsim.simulate(sc, "aoi-journal", seed=2)
    assert not by_range.periods["selected"].equals(by_sigma.periods["selected"])
    assert by_range.policy == "aoi-journal:weight=range"


def test_without_positions_it_is_one_line_before_any_work():
    with pytest.raises(ConfigError, match=r"^policy 'aoi:weight=range' needs node positions"):
        crnsim.simulate(Scenario(n_cpi=50), "aoi:weight=range", seed=0)
    with pytest.raises(ConfigError, match="unknown weight 'distance'"):
        crnsim.simulate(Scenario(n_cpi=50, **DISK), "aoi:weight=distance", seed=0)
    res = CliRunner().invoke(app, ["run", "--policy", "aoi:weight=range", "--n-cpi", "50"])
    assert res.exit_code == 2
    assert "needs node positions" in res.output and len(res.output.strip().splitlines()) == 1
    # A hand-made view without positions is refused by the weights themselves.
    v = random_view(np.random.default_rng(0))
    with pytest.raises(ConfigError, match="needs node positions"):
        aoi_weights(v, weight="range")


def test_a_grid_is_refused_at_the_first_point_without_positions():
    from crnsim.experiments.grid import Grid

    base = Scenario(n_cpi=50)
    points = [{"layout.kind": "uniform", "sensing.kind": "disk"}, {"capacity": 2}]
    with pytest.raises(ConfigError, match=r"^grid point 1: policy 'aoi:weight=range' needs"):
        Grid(base, points, ["aoi", "aoi:weight=range"], runs=1).validate()
    Grid(base, points[:1], ["aoi", "aoi:weight=range"], runs=1).validate()
    # paired with the point that has positions only: accepted
    pairs = [(0, "aoi:weight=range"), (1, "aoi")]
    Grid(base, points, ["aoi"], runs=1, pairs=pairs).validate()
    with pytest.raises(ConfigError, match=r"^grid point 1: "):
        Grid(base, points, ["aoi"], runs=1, pairs=[(1, "aoi:weight=range")]).validate()
