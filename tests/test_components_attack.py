"""Layered settings, presets, sweeps and components attacked as a user would (crnsim.model;
docs/components.md): every setting given is the one run, or a one-line error says why."""

from __future__ import annotations

import numpy as np
import pytest

from crnsim import ConfigError, Scenario
from crnsim.simulation import streams
from crnsim.targets import simulate_targets

USER = "tests.components_user"


def test_a_copy_keeps_every_option_whatever_the_order_of_its_keys():
    sc = Scenario(report_variance="filter", between_updates="predict")
    assert sc.replace() == sc
    assert sc.replace(capacity=2).report_variance == "filter"
    assert (
        Scenario(**Scenario(fusion="information", report_variance="filter").to_dict())
        .replace(n_cpi=10)
        .report_variance
        == "filter"
    )
    # One layer's kind comes before its options, wherever the dict puts them.
    assert Scenario().replace(observe_prob=0.3, sensing="paper").observe_prob == 0.3
    mine = Scenario.from_mapping(
        {"sensing.fraction": 0.2, "sensing": {"kind": f"{USER}:FirstNodes"}}
    )
    assert mine.components.sensing.fraction == 0.2


@pytest.mark.parametrize(
    "layer",
    [
        {"observe_prob": 0.3, "sensing": {"observe_prob": 0.4}},
        {"observe_prob": 0.3, "sensing": "paper:observe_prob=0.4"},
        {"sensing.kind": "paper", "sensing": {"kind": "paper"}},
        {"capacity": 2, "capacity.c": 3},
    ],
)
def test_one_layer_giving_an_option_twice_is_refused(layer):
    with pytest.raises(ConfigError, match="also given") as info:
        Scenario.from_mapping(layer)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="also given"):
        Scenario().replace(**layer)


def test_the_flat_name_fusion_changes_only_the_kind_as_in_0_1():
    sc = Scenario(report_variance="filter", between_updates="predict")
    for kind in ("information", "covariance-intersection", "mean"):
        new = sc.replace(fusion=kind)
        assert (new.fusion, new.report_variance, new.between_updates) == (kind, "filter", "predict")
    table = Scenario(fusion={"kind": "information", "report_variance": "filter"})
    assert table.replace(fusion="mean").report_variance == "filter"
    # The new spellings of a kind start the family afresh, as documented.
    assert sc.replace(**{"fusion.kind": "information"}).report_variance == "measurement"


def test_a_presets_changes_merge_with_its_settings():
    assert Scenario.preset("tight", **{"capacity.c": 3}).capacity == 3
    assert Scenario.preset("sparse", sensing={"observe_prob": 0.3}).observe_prob == 0.3
    coin = Scenario.preset("sparse", sensing=f"{USER}:Coin")
    assert coin.components.sensing.p == 0.3
    with pytest.raises(ConfigError, match="field 'preset': must be a preset name, got 3"):
        Scenario.from_mapping({"preset": "tight"}, preset=3)
    with pytest.raises(ConfigError, match="must be a preset name"):
        Scenario.preset(3)


@pytest.mark.parametrize(
    "kw",
    [
        {"sensing": f"{USER}:DrawsTwice"},  # inherits the paper's stream = "scene"
        {"sensing": f"{USER}:Coin:p=0.9"},
        {"noise": f"{USER}:RangeNoise"},
    ],
)
def test_a_users_component_sees_the_papers_targets(kw):
    """Common random numbers between the paper's component and a user's: the targets'
    births, lifetimes and turns are the same (docs/components.md, "Random numbers")."""
    paper = simulate_targets(Scenario(n_cpi=300), streams(1)["scene"])
    mine = simulate_targets(Scenario(n_cpi=300, **kw), streams(1)["scene"])
    np.testing.assert_array_equal(paper.position, mine.position)
    np.testing.assert_array_equal(paper.last, mine.last)
    if "sensing" in kw:
        np.testing.assert_array_equal(paper.variance, mine.variance)
    else:
        np.testing.assert_array_equal(paper.visible, mine.visible)


@pytest.mark.parametrize(
    ("name", "base"),
    [
        ("targets", "Targets"),
        ("sensing", "Sensing"),
        ("noise", "Noise"),
        ("filter", "Filter"),
        ("association", "Association"),
        ("fusion", "Fusion"),
        ("capacity", "Capacity"),
        ("channel", "Channel"),
    ],
)
def test_a_familys_base_class_is_not_a_kind(name, base):
    with pytest.raises(ConfigError, match=f"the base class of the {name} family") as info:
        Scenario(**{name: f"crnsim.model.{name}:{base}"})
    assert str(info.value).startswith(f"field '{name}'")


def test_a_component_whose_construction_raises_is_a_one_line_error():
    with pytest.raises(ConfigError, match="InitBug raised RuntimeError: my init bug") as info:
        Scenario(sensing=f"{USER}:InitBug")
    assert str(info.value).startswith("field 'sensing'") and "\n" not in str(info.value)


def test_a_sections_kind_must_be_a_string():
    with pytest.raises(ConfigError, match=r"field 'sensing\.kind': must be a string, got None"):
        Scenario(sensing={"kind": None})


def test_a_sweeps_scenario_table_reads_as_a_file_and_no_grid_key_shadows_it(tmp_path):
    from crnsim.experiments import load_sweep

    f = tmp_path / "sweep.toml"
    f.write_text(
        '[scenario]\npreset = "tight"\nn_cpi = 50\n[grid]\n"sensing.observe_prob" = [0.1, 0.3]\n'
    )
    grid = load_sweep(f)
    assert grid.scenario(1).capacity == 2 and grid.scenario(1).observe_prob == 0.3
    # 0.1's sweep of the fusion rule keeps the [scenario]'s fusion options at every point.
    f.write_text(
        '[scenario]\nreport_variance = "filter"\n[grid]\nfusion = ["mean", "information"]\n'
    )
    grid = load_sweep(f)
    assert [grid.scenario(i).report_variance for i in (0, 1)] == ["filter", "filter"]
    coin = f'"{USER}:Coin"'
    for scenario, grid_line, said in [
        ("observe_prob = 0.1", '"sensing.observe_prob" = [0.2, 0.3]', "also fixed in"),
        ("[scenario.sensing]\nobserve_prob = 0.1", "observe_prob = [0.2, 0.3]", "also fixed in"),
        ("observe_prob = 0.1", f'"sensing.kind" = ["paper", {coin}]', "would be ignored"),
        ('"sensing.kind" = "paper"', f"sensing = [{coin}]", "also fixed in"),
    ]:
        f.write_text(f"[scenario]\nn_cpi = 50\n{scenario}\n[grid]\n{grid_line}\n")
        with pytest.raises(ConfigError, match=said) as info:
            load_sweep(f)
        assert "[scenario]" in str(info.value) and "\n" not in str(info.value)


def test_a_compare_scenario_file_takes_a_users_kind_and_a_preset(tmp_path):
    from crnsim.experiments.suite import load_scenario_file

    f = tmp_path / "mine.toml"
    f.write_text(f'n_cpi = 100\n[sensing]\nkind = "{USER}:FirstNodes"\nfraction = 0.2\n')
    mine = load_scenario_file(f)
    assert mine.scenario() == Scenario(n_cpi=100, sensing=f"{USER}:FirstNodes:fraction=0.2")
    f.write_text('preset = "tight"\nn_cpi = 100\n')
    assert load_scenario_file(f).scenario() == Scenario.preset("tight", n_cpi=100)


def test_info_gain_with_a_noise_that_has_no_typical_variance_is_bad_input(tmp_path):
    from crnsim.status import ensure_compiled
    from tests.cli_checks import cli, refused

    cfg = tmp_path / "ig.toml"
    cfg.write_text(f'n_cpi = 30\nnoise = "{USER}:RangeNoise"\n')
    out = tmp_path / "out"
    ensure_compiled()  # its one-time note is not the error line
    res = cli("run", "--config", cfg, "--policy", "info-gain", "--out", out)
    refused(res, "RangeNoise", "typical_variance", "info-gain")
    assert not out.exists()


def test_an_unknown_preset_is_blamed_where_it_was_given(tmp_path):
    from tests.cli_checks import cli, refused

    cfg = tmp_path / "s.toml"
    cfg.write_text("n_cpi = 30\n")
    refused(cli("run", "--config", cfg, "--preset", "nope"), "--preset: unknown preset 'nope'")
    cfg.write_text('preset = "nope"\n')
    refused(cli("run", "--config", cfg), "s.toml: field 'preset': unknown preset 'nope'")


def test_components_given_whole_and_a_family_again_is_refused_in_any_order():
    other = Scenario(capacity=3, observe_prob=0.4)
    for kw in ({"components": other.components, "capacity": 4},):
        with pytest.raises(ConfigError, match="field 'capacity': also given in 'components'"):
            Scenario(**kw)
        with pytest.raises(ConfigError, match="field 'capacity': also given in 'components'"):
            Scenario(**dict(reversed(kw.items())))
    assert Scenario(n_cpi=10).replace(components=other.components) == other.replace(n_cpi=10)
