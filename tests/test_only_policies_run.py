"""Only policies run: an import-path spec (``mod:Class`` on the command line, in a sweep file,
in ``compare --policy``) resolves to a policy class or a registered factory, checked before
anything of it is called; options are literals. And honest grids: duplicate grid values and
policies are refused, a Scenario is never unvalidated, ``simulate`` and ``Grid`` check the
kinds of their arguments."""

import pytest
from typer.testing import CliRunner

from crnsim import ConfigError, Scenario, simulate
from crnsim.cli import app
from crnsim.experiments import Grid, load_sweep
from crnsim.experiments.suite import SUITE, suite_grid
from crnsim.policies import resolve
from crnsim.policies.registry import build, is_policy_class
from crnsim.simulation import as_scenario
from tests.cli_checks import refused

runner = CliRunner()

#: Specs that name code which is not a policy; each would run a command if it were called.
ATTACKS = [
    "subprocess:Popen:args=touch pwned,shell=true",
    "subprocess:run:args=touch pwned,shell=true",
    "os:system:command=touch pwned",
    "builtins:exec:source=open('pwned' + chr(0x2f) * 0 + '', 'w')",
    "selectors:DefaultSelector",  # a class with a select method, but not select(view, rng)
    "pathlib:Path:touch",
]


@pytest.mark.parametrize("spec", ATTACKS)
def test_a_spec_that_is_not_a_policy_is_refused_before_it_runs(spec, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"not a policy|must be key=value"):
        resolve(spec)
    refused(runner.invoke(app, ["run", "--policy", spec, "--n-cpi", "20"]), "policy")
    sweep = tmp_path / "s.toml"
    sweep.write_text(f"runs = 1\npolicies = [{spec!r}]\n[grid]\ncapacity = [2]\n")
    with pytest.raises(ConfigError, match="field 'policies'"):
        load_sweep(sweep)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # nothing ran


def test_popen_is_refused_without_being_called(monkeypatch):
    import subprocess

    calls = []
    monkeypatch.setattr(subprocess.Popen, "__init__", lambda *a, **k: calls.append(a))
    with pytest.raises(ConfigError, match="subprocess:Popen is not a policy"):
        resolve("subprocess:Popen:args=true")
    assert calls == []


def test_policy_classes_and_registered_factories_still_resolve():
    assert resolve("tests.policies.user_policies:FirstAvailable:skip=1").skip == 1
    assert resolve("crnsim.policies:AoI:quality=2").quality == 2
    assert resolve("ucb:c=2").c == 2

    class StaticSelect:
        @staticmethod
        def select(view, rng):
            return []

    class NoSelect:
        pass

    class KernelsOnly:  # a compiled policy: kernels(setting), no select
        def kernels(self, setting):
            return None

    class WrongKernels:
        def kernels(self):
            return None

    assert is_policy_class(StaticSelect) and is_policy_class(KernelsOnly)
    assert not is_policy_class(NoSelect) and not is_policy_class(WrongKernels)
    with pytest.raises(ConfigError, match="no select"):
        resolve(NoSelect)


@pytest.mark.parametrize("value", [[1], {"a": 1}, None, object()])
def test_options_are_literals(value):
    from crnsim.policies.aoi import AoI

    with pytest.raises(ConfigError, match="option 'quality' must be a number, a bool or a string"):
        build(AoI, {"quality": value}, "aoi")


# --- duplicates ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("grid", "words"),
    [
        ("capacity = [2, 2]", ["grid.capacity", "2 given twice"]),
        ("birth_rate = [0.1, 0.2, 0.1]", ["grid.birth_rate", "0.1 given twice"]),
        ("update_prob = [1, 1.0]", ["grid.update_prob", "given twice"]),
    ],
)
def test_a_grid_value_given_twice_is_refused(tmp_path, grid, words):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'runs = 1\npolicies = ["aoi"]\n[grid]\n{grid}\n')
    with pytest.raises(ConfigError) as err:
        load_sweep(sweep)
    assert all(w in str(err.value) for w in words) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("policies", "words"),
    [
        (["aoi", "aoi"], ["'aoi' is given twice"]),
        (["UCB:c=2", "ucb:c=2"], ["'UCB:c=2' and 'ucb:c=2' are the same policy"]),
        (["ucb:c=2", "ucb:C=2.0"], ["are the same policy"]),
        (["aoi", "AoI:method=greedy-matching"], ["are the same policy"]),
    ],
)
def test_a_policy_given_twice_is_refused(tmp_path, policies, words):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f"runs = 1\npolicies = {policies!r}\n[grid]\ncapacity = [2]\n")
    with pytest.raises(ConfigError) as err:
        load_sweep(sweep)
    assert all(w in str(err.value) for w in words), err.value
    with pytest.raises(ConfigError, match=r"same policy|given twice"):
        Grid(Scenario(), [{}], policies, 1, 0).validate()


def test_distinct_policies_and_points_pass():
    Grid(Scenario(), [{"capacity": 2}, {"capacity": 3}], ["ucb:c=2", "ucb:c=3"], 1, 0).validate()


def test_a_point_given_twice_is_refused():
    with pytest.raises(ConfigError, match="points 0 and 1 are the same scenario"):
        Grid(Scenario(), [{"capacity": 2}, {"capacity": 2}], ["aoi"], 1, 0).validate()
    with pytest.raises(ConfigError, match="points 0 and 1 are the same scenario"):
        Grid(Scenario(capacity=2), [{}, {"capacity": 2}], ["aoi"], 1, 0).validate()


def test_compare_takes_the_reference_in_any_spelling_once():
    grid = suite_grid([SUITE["paper"]], ["AOI", "random"], runs=1, quick=True)
    assert [p for p in grid.policies if str(p).lower().startswith("aoi")] == ["aoi"]


# --- a Scenario is never unvalidated; argument kinds -----------------------------------------


def test_model_copy_and_model_construct_validate():
    with pytest.raises(ConfigError, match="field 'capacity'"):
        Scenario().model_copy(update={"capacity": 0})
    with pytest.raises(ConfigError, match="field 'capacity'"):
        Scenario.model_construct(capacity=0)
    assert Scenario().model_copy(update={"capacity": 3}).capacity == 3
    assert Scenario().model_copy() == Scenario()
    with pytest.raises(TypeError, match="argument 'update' must be a mapping"):
        Scenario().model_copy(update=[("capacity", 3)])


def test_simulate_takes_a_scenario_a_preset_or_a_mapping():
    assert as_scenario("Paper") == Scenario()
    assert as_scenario({"n_cpi": 30}) == Scenario(n_cpi=30)
    assert (
        simulate(scenario={"n_cpi": 30}, seed=1).summary()
        == simulate(Scenario(n_cpi=30), seed=1).summary()
    )
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        simulate(scenario="nope")
    for bad in (42, ["n_cpi"], Scenario):
        with pytest.raises(TypeError, match=r"argument 'scenario' must be a crnsim\.Scenario"):
            simulate(scenario=bad)


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"base": {"n_cpi": 30}}, "base"),
        ({"points": "abc"}, "points"),
        ({"points": [1, 2]}, "points"),
        ({"points": [{3: 1}]}, "points"),
        ({"policies": "aoi"}, "policies"),
        ({"pairs": [(0,)]}, "pairs"),
    ],
)
def test_grid_checks_the_kinds_of_its_fields(kw, name):
    args = {"base": Scenario(), "points": [{}], "policies": ["aoi"], "runs": 1, **kw}
    with pytest.raises(TypeError, match=f"Grid: argument '{name}'"):
        Grid(**args)


def test_a_pair_of_no_point_is_refused():
    with pytest.raises(ConfigError, match="point index 3 is not a grid point"):
        Grid(Scenario(), [{}], ["aoi"], 1, pairs=[(3, "aoi")])
