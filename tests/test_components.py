"""Component families and the sectioned scenario (crnsim.model; docs/components.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.errors import PolicyError, UserCodeError
from crnsim.model import available, component, families, family, register
from crnsim.model.sensing import PaperSensing
from crnsim.simulation import network_key, simulate, streams
from crnsim.targets import simulate_targets
from tests.components_user import FirstNodes, MyFilter

USER = "tests.components_user"

#: crnsim 0.1's flat scenario, written out: the flat form of the paper's components must
#: stay exactly this (keys, order, values, types).
FLAT_01 = {
    "n_nodes": 15, "capacity": 5, "birth_rate": 0.1, "retire_prob": 0.005, "turn_prob": 0.01,
    "region_size": 1000.0, "speed_min": 1.0, "speed_max": 5.0, "initial_scene": "steady",
    "retire_on_exit": False, "observe_prob": 0.2, "variance_shape": 2.0, "variance_scale": 1.0,
    "process_noise": 0.05, "flag_threshold": 5.0, "flag_hold": 10, "track_timeout": 3,
    "timeout_unit": "cpi", "report_variance": "measurement", "update_prob": 0.25,
    "fusion": "mean", "age_unit": "update", "between_updates": "hold", "alpha": 0.01,
    "beta": 1.0, "gamma": -1.0, "gospa_cutoff": 50.0, "gospa_order": 2.0, "n_cpi": 2000,
    "dt": 1.0,
}  # fmt: skip


def test_the_paper_scenario_keeps_its_flat_form():
    d = Scenario().to_dict()
    assert list(d) == list(FLAT_01)
    assert json.dumps(d) == json.dumps(FLAT_01)
    assert Scenario().model_dump() == d
    assert list(Scenario.fields()) == list(FLAT_01)
    assert all(info.description for info in Scenario.fields().values())


def test_every_family_has_the_papers_kind_as_default():
    names = [f.name for f in families()]
    assert names == [
        "targets", "layout", "sensing", "noise", "filter", "association", "fusion", "capacity",
        "channel",
    ]  # fmt: skip
    sc = Scenario()
    for fam in families():
        comp = sc.components.get(fam.name)
        assert fam.kinds[fam.default] is type(comp)
        assert comp.spec() == fam.default
        assert available(fam.name)[0] == fam.default


@pytest.mark.parametrize(
    "spellings",
    [
        [{"capacity": 2}, {"capacity": {"c": 2}}, {"capacity.c": 2}, {"capacity": "fixed:c=2"}],
        [
            {"observe_prob": 0.3},
            {"sensing": {"kind": "paper", "observe_prob": 0.3}},
            {"sensing.observe_prob": 0.3},
            {"sensing": "paper:observe_prob=0.3"},
            {"sensing": PaperSensing(observe_prob=0.3)},
        ],
        [{"variance_shape": 3.0}, {"noise.shape": 3.0}, {"noise": {"shape": 3.0}}],
        [
            {"fusion": "information"},
            {"fusion.kind": "information"},
            {"fusion": {"kind": "information"}},
        ],
        [{"process_noise": 0.1}, {"filter.process_noise": 0.1}, {"filter": "kf:process_noise=0.1"}],
    ],
)
def test_the_three_spellings_make_one_scenario(spellings):
    made = [Scenario(**kw) for kw in spellings]
    assert all(sc == made[0] for sc in made)
    assert made[0] != Scenario()
    assert all(sc.to_dict() == made[0].to_dict() for sc in made)


@pytest.mark.parametrize(
    ("kw", "named"),
    [
        ({"capacity": 0}, "field 'capacity':"),
        ({"capacity": {"c": 0}}, "field 'capacity.c':"),
        ({"capacity.c": 0}, "field 'capacity.c':"),
        (
            {"sensing": {"kind": "paper", "coverage": 0.1}},
            "field 'sensing.coverage': not an option",
        ),
        ({"sensing.coverage": 0.1}, "field 'sensing.coverage':"),
        ({"sensing": "cone"}, "field 'sensing': unknown sensing kind 'cone'"),
        ({"sensing.kind": "cone"}, "field 'sensing.kind': unknown sensing kind"),
        ({"observe_prob": 2.0}, "field 'observe_prob':"),
        (
            {"sensing": f"{USER}:FirstNodes", "observe_prob": 0.3},
            "field 'observe_prob': not an option",
        ),
        ({"speed_min": 9.0}, "field 'speed_min':"),
        ({"observe_prob": 0.3, "sensing.observe_prob": 0.4}, "also given as"),
        ({"sensing": 3}, "field 'sensing': give a table"),
        ({"bogus.x": 1}, "field 'bogus.x': unknown field"),
        ({"sensing": {"kind": 3}}, "field 'sensing.kind': must be a string"),
        ({"sensing": "nomodule_xyz:Thing"}, "no module named 'nomodule_xyz'"),
        ({"sensing": f"{USER}:MyFilter"}, "not a subclass of crnsim.model.sensing.Sensing"),
        ({"noise": PaperSensing()}, "a sensing component, not a noise one"),
    ],
)
def test_errors_name_the_key_as_written(kw, named):
    with pytest.raises(ConfigError) as info:
        Scenario(**kw)
    assert named in str(info.value)
    assert "\n" not in str(info.value)


def test_a_user_kind_round_trips_through_its_flat_form():
    sc = Scenario(sensing={"kind": f"{USER}:FirstNodes", "fraction": 0.2}, capacity=3)
    d = sc.to_dict()
    assert d["sensing.kind"] == f"{USER}:FirstNodes" and d["sensing.fraction"] == 0.2
    assert "observe_prob" not in d
    keys = list(d)
    assert keys.index("sensing.kind") == keys.index("retire_on_exit") + 1  # p_o's place
    assert Scenario(**d) == sc
    assert Scenario(**json.loads(json.dumps(d))) == sc
    assert sc.components.sensing.spec() == f"{USER}:FirstNodes:fraction=0.2"
    assert sc.get("sensing.kind") == f"{USER}:FirstNodes" and sc.get("capacity") == 3
    with pytest.raises(ConfigError, match="has no option 'observe_prob'"):
        _ = sc.observe_prob


def test_replace_resets_a_family_whose_kind_changes_and_keeps_the_rest():
    sc = Scenario(observe_prob=0.4, capacity=2)
    new = sc.replace(**{"sensing.kind": f"{USER}:Coin"})
    assert type(new.components.sensing).__name__ == "Coin" and new.capacity == 2
    assert new.components.sensing.p == 0.3  # the new kind's default
    back = new.replace(sensing="paper")
    assert back.observe_prob == 0.2  # the paper's default, not 0.4
    assert sc.replace(observe_prob=0.1).observe_prob == 0.1
    assert sc.replace(**{"sensing.observe_prob": 0.1}) == sc.replace(observe_prob=0.1)
    assert sc.model_copy(update={"capacity": 4}).capacity == 4


def test_a_user_sensing_component_decides_visibility_and_moves_no_other_draw():
    base = Scenario(n_cpi=200)
    mine = base.replace(sensing=f"{USER}:FirstNodes:fraction=0.4")
    coin = base.replace(sensing=f"{USER}:Coin:p=0.7")
    t_first = simulate_targets(mine, streams(3)["scene"])
    t_coin = simulate_targets(coin, streams(3)["scene"])
    k = round(0.4 * base.n_nodes)
    assert t_first.visible[:, :k].all() and not t_first.visible[:, k:].any()
    assert 0.6 < t_coin.visible.mean() < 0.8
    # Their own streams: the targets' motion is the same under both (common random numbers).
    np.testing.assert_array_equal(t_first.position, t_coin.position)
    np.testing.assert_array_equal(t_first.variance, t_coin.variance)
    # The paper's component draws from the scene stream, as in 0.1: the digests check it.
    again = simulate_targets(coin, streams(3)["scene"])
    np.testing.assert_array_equal(again.visible, t_coin.visible)


def test_a_user_noise_component_sets_sigma():
    sc = Scenario(n_cpi=100, noise=f"{USER}:RangeNoise:per_km=2")
    truth = simulate_targets(sc, streams(0)["scene"])
    assert (truth.variance >= 0.1).all() and truth.variance.std() > 0
    first = truth.position[truth.rows_start[truth.n_rows > 0]]
    assert first.shape[0] > 0


@pytest.mark.parametrize(
    ("kw", "error", "text"),
    [
        ({"sensing": f"{USER}:WrongShape"}, UserCodeError, "WrongShape.visible returned shape"),
        ({"sensing": f"{USER}:NotBool"}, UserCodeError, "returned dtype float64, expected bool"),
        ({"sensing": f"{USER}:Raises"}, PolicyError, "Raises.visible raised RuntimeError: my bug"),
        ({"noise": f"{USER}:NegativeNoise"}, UserCodeError, "not finite and positive"),
    ],
)
def test_a_broken_component_is_named_in_one_line(kw, error, text):
    with pytest.raises(error) as info:
        simulate(Scenario(n_cpi=30, **kw), "round-robin", seed=0)
    assert text in str(info.value) and "\n" not in str(info.value)


def test_registration_entry_points_and_closed_families(monkeypatch):
    fam = family("sensing")
    monkeypatch.setitem(fam.kinds, "paper", fam.kinds["paper"])  # restored after the test
    register("sensing", FirstNodes)
    try:
        assert "first-nodes" in available("sensing")
        assert Scenario(sensing="first-nodes:fraction=0.1").components.sensing.fraction == 0.1
        assert component("sensing", "FIRST-NODES").spec() == "first-nodes"
        with pytest.raises(ConfigError, match="already registered"):
            register("sensing", type("Other", (FirstNodes,), {"kind": "first-nodes"}))
    finally:
        del fam.kinds["first-nodes"]
    with pytest.raises(ConfigError, match="the filter family takes only the kinds crnsim ships"):
        register("filter", MyFilter)
    with pytest.raises(ConfigError, match="takes only the kinds crnsim ships"):
        Scenario(filter=f"{USER}:MyFilter")
    with pytest.raises(ConfigError, match="not a subclass"):
        register("noise", FirstNodes)

    class EP:
        name, value = "coin", f"{USER}:Coin"

        def load(self):
            from tests.components_user import Coin

            return Coin

    monkeypatch.setattr(
        "crnsim.model.registry.entry_points",
        lambda group: [EP()] if group == "crnsim.sensing" else [],
    )
    assert "coin" in available("sensing")
    assert Scenario(sensing="coin:p=0.5").components.sensing.p == 0.5


def test_presets_and_files(tmp_path):
    assert Scenario.preset("paper") == Scenario()
    assert Scenario.preset("tight").capacity == 2
    assert Scenario.preset("large", capacity=3).n_nodes == 60
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        Scenario.preset("nope")
    f = tmp_path / "s.toml"
    f.write_text(
        f'preset = "tight"\nn_cpi = 50\n[sensing]\nkind = "{USER}:FirstNodes"\nfraction = 0.3\n'
        "[noise]\nshape = 3.0\n"
    )
    sc = Scenario.from_toml(f)
    assert sc.capacity == 2 and sc.n_cpi == 50 and sc.variance_shape == 3.0
    assert sc.components.sensing.fraction == 0.3
    assert Scenario.from_toml(f, preset="tight") == sc
    with pytest.raises(ConfigError, match="give the preset once"):
        Scenario.from_toml(f, preset="dense")
    f.write_text('[sensing]\nkind = "paper"\ncoverage = 0.1\n')
    with pytest.raises(ConfigError, match=r"s\.toml: field 'sensing\.coverage': not an option"):
        Scenario.from_toml(f)


def test_only_fc_families_share_a_network():
    sc = Scenario(n_cpi=50)
    assert network_key(sc) == network_key(sc.replace(fusion="information", capacity=2))
    assert network_key(sc) != network_key(sc.replace(sensing=f"{USER}:Coin"))
    assert network_key(sc) != network_key(sc.replace(observe_prob=0.3))


def test_simulate_with_a_user_component_is_deterministic():
    sc = Scenario(n_cpi=120, sensing=f"{USER}:Coin:p=0.5")
    a = simulate(sc, "aoi", seed=4)
    b = simulate(sc, "aoi", seed=4)
    assert a.periods.equals(b.periods)
    assert not a.periods.equals(simulate(Scenario(n_cpi=120), "aoi", seed=4).periods)
    assert crnsim.Scenario is Scenario


def test_merged_layers_replace_spellings_and_reset_kinds():
    from crnsim.model.sections import merged

    assert merged({"observe_prob": 0.2}, {"sensing.observe_prob": 0.3}) == {
        "sensing.observe_prob": 0.3
    }
    assert merged({"observe_prob": 0.2, "capacity": 5}, {"sensing.kind": "x:Y"}) == {
        "capacity": 5,
        "sensing.kind": "x:Y",
    }
    assert merged({"sensing": "paper:observe_prob=0.1"}, {"sensing": {"observe_prob": 0.4}}) == {
        "sensing": {"kind": "paper", "observe_prob": 0.4}
    }
    assert merged({"capacity": 5}, {"capacity": {"c": 3}}) == {"capacity.c": 3}


def test_a_sweep_varies_nested_options_and_kinds_on_any_worker_count(tmp_path):
    from crnsim.experiments import load_sweep, run_grid

    f = tmp_path / "sweep.toml"
    f.write_text(
        'runs = 2\npolicies = ["aoi", "round-robin"]\n[scenario]\nn_cpi = 120\n'
        f'[grid]\n"sensing.kind" = ["paper", "{USER}:Coin"]\ncapacity = [2, 4]\n'
    )
    grid = load_sweep(f)
    assert [p["sensing.kind"] for p in grid.points] == ["paper"] * 2 + [f"{USER}:Coin"] * 2
    assert grid.scenario(3).components.sensing.p == 0.3 and grid.scenario(3).capacity == 4
    one = run_grid(grid, workers=1, progress=False)
    two = run_grid(grid, workers=2, progress=False, block_tasks=1)
    assert one.equals(two)
    assert set(one["sensing.kind"]) == {"paper", f"{USER}:Coin"}
    by_kind = one.groupby("sensing.kind")["mean_gospa"].mean()
    assert by_kind["paper"] != by_kind[f"{USER}:Coin"]
    f.write_text('[scenario]\nn_cpi = 50\n[grid]\n"sensing.p" = [0.1, 0.2]\n')
    with pytest.raises(ConfigError, match=r"field 'grid\.sensing\.p': not an option"):
        load_sweep(f)
    f.write_text('[grid]\n"bogus.p" = [0.1]\n')
    with pytest.raises(ConfigError, match=r"field 'grid\.bogus\.p': unknown Scenario field"):
        load_sweep(f)


@pytest.mark.filterwarnings("ignore:Field name")  # pydantic's own warning, before ours
def test_an_option_may_not_hide_what_the_engine_reads():
    from crnsim.model.sensing import Sensing

    with pytest.raises(TypeError, match=r"option 'share' hides Sensing\.share"):
        type("Bad", (Sensing,), {"__annotations__": {"share": float}, "share": 0.5})
    with pytest.raises(TypeError, match="hides"):
        type("Bad", (Sensing,), {"__annotations__": {"spec": str}, "spec": "x"})


def test_the_report_says_which_components_differ_from_the_paper():
    from crnsim.paper.setting import changes_from_paper, scenario_table

    sc = Scenario(sensing=f"{USER}:FirstNodes:fraction=0.3")
    text = changes_from_paper(("aoi", "ucb", "random"), sc)
    assert f"sensing.kind = '{USER}:FirstNodes' (paper: 'not set')" in text
    assert "observe_prob = 'not set' (paper: 0.2)" in text
    rows = scenario_table(sc).set_index("Parameter")
    assert rows.loc["sensing.fraction", "Value"] == 0.3
    assert "Share of nodes" in rows.loc["sensing.fraction", "Meaning"]


def test_a_suite_scenario_file_takes_sections_and_presets(tmp_path):
    from crnsim.experiments.suite import load_scenario_file

    f = tmp_path / "mine.toml"
    f.write_text(f'preset = "tight"\n[sensing]\nkind = "{USER}:FirstNodes"\nfraction = 0.4\n')
    got = load_scenario_file(f)
    assert got.changes == {
        "capacity": 2,
        "sensing.kind": f"{USER}:FirstNodes",
        "sensing.fraction": 0.4,
    }
    assert got.scenario() == Scenario.preset("tight", sensing=f"{USER}:FirstNodes:fraction=0.4")


def test_get_reads_a_whole_family_too():
    sc = Scenario(observe_prob=0.3)
    assert sc.get("sensing") == sc.components.sensing and sc.get("sensing").observe_prob == 0.3
