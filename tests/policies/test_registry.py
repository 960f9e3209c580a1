"""The policy registry: every spec form, entry points, and a bad spec named in one line."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import crnsim
from crnsim.errors import ConfigError
from crnsim.policies import (
    UCB,
    AoI,
    BasePolicy,
    Full,
    Random,
    RoundRobin,
    available,
    label,
    make_policy,
    register,
    registry,
    resolve,
)
from crnsim.specs import format_value, parse_value
from tests.policies import user_policies


@pytest.fixture
def clean_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Registrations and loaded entry points of a test stay in that test."""
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_LOADED", {})


# --- spec forms ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "cls", "params"),
    [
        ("aoi", AoI, {"method": "greedy-matching", "age": "previous"}),
        ("aoi:coverage", AoI, {"method": "coverage", "age": "previous"}),
        ("aoi:method=coverage", AoI, {"method": "coverage", "age": "previous"}),
        ("aoi:hungarian,age=incremented", AoI, {"method": "hungarian", "age": "incremented"}),
        ("ucb", UCB, {"c": 1.0, "reward": "sum"}),
        ("ucb:c=2,reward=mean", UCB, {"c": 2, "reward": "mean"}),
        ("ucb:c=0.5", UCB, {"c": 0.5, "reward": "sum"}),
        (" ucb : c = 2 , reward = mean ", UCB, {"c": 2, "reward": "mean"}),
        ("random", Random, {}),
        ("round-robin", RoundRobin, {}),
        ("full", Full, {}),
        ("crnsim.policies.ucb:UCB:c=3", UCB, {"c": 3, "reward": "sum"}),
        ("tests.policies.user_policies:FirstAvailable", user_policies.FirstAvailable, {"skip": 0}),
        (
            "tests.policies.user_policies:FirstAvailable:skip=2",
            user_policies.FirstAvailable,
            {"skip": 2},
        ),
    ],
)
def test_every_spec_form(spec: str, cls: type, params: dict[str, object]) -> None:
    policy = resolve(spec)
    assert type(policy) is cls
    got = policy.get_params()
    if cls is AoI:  # the family's options keep their defaults here
        family = {"index": "age", "quality": 1.0, "alpha": None, "beta": None, "gamma": None}
        family["weight"] = "sigma"
        assert {k: got.pop(k) for k in family} == family
    assert got == params


def test_names_and_keys_are_case_insensitive() -> None:
    assert type(resolve("UCB")) is UCB
    assert type(resolve("Round-Robin")) is RoundRobin
    ucb = resolve("UCB:C=2,Reward=mean")
    assert (ucb.c, ucb.reward) == (2, "mean")
    assert resolve("AoI:coverage").method == "coverage"
    assert type(make_policy("FULL")) is Full


def test_an_import_path_to_an_object_returns_that_object() -> None:
    assert resolve("tests.policies.user_policies:FIRST") is user_policies.FIRST


def test_objects_classes_and_factories() -> None:
    obj = UCB(c=2.0)
    assert resolve(obj) is obj
    assert type(resolve(UCB)) is UCB
    made = resolve(lambda: user_policies.FirstAvailable(skip=3))
    assert isinstance(made, user_policies.FirstAvailable) and made.skip == 3


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("true", True),
        ("False", False),
        ("3", 3),
        ("-2", -2),
        ("2.5", 2.5),
        ("1e-3", 1e-3),
        ("'3'", "3"),
        ('"true"', "true"),
        ("mean", "mean"),
    ],
)
def test_values_are_parsed(text: str, value: object) -> None:
    got = parse_value(text)
    assert got == value and type(got) is type(value)


@given(
    st.one_of(
        st.booleans(),
        st.integers(-(10**12), 10**12),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text("abcXYZ019-_. ,=:", min_size=1),
    )
)
def test_format_value_reads_back(value: object) -> None:
    back = parse_value(format_value(value))
    assert back == value and isinstance(back, bool) == isinstance(value, bool)


@pytest.mark.parametrize(
    ("policy", "name"),
    [
        (AoI(), "aoi"),
        (AoI(method="coverage"), "aoi:method=coverage"),
        (AoI(method="coverage", age="incremented"), "aoi:method=coverage,age=incremented"),
        (UCB(), "ucb"),
        (UCB(c=2.0, reward="mean"), "ucb:c=2,reward=mean"),
        (UCB(c=0.25), "ucb:c=0.25"),
        (Random(), "random"),
        (RoundRobin(), "round-robin"),
        (Full(), "full"),
        (user_policies.FirstAvailable(), "tests.policies.user_policies:FirstAvailable"),
        (
            user_policies.FirstAvailable(skip=2),
            "tests.policies.user_policies:FirstAvailable:skip=2",
        ),
    ],
)
def test_a_policy_is_named_by_the_spec_that_rebuilds_it(policy: BasePolicy, name: str) -> None:
    assert policy.name == name
    assert label(policy) == name
    again = resolve(name)
    assert type(again) is type(policy) and again.get_params() == policy.get_params()


def test_results_name_the_policy_by_its_spec() -> None:
    sc = crnsim.Scenario(n_cpi=200)
    by_spec = crnsim.simulate(sc, "ucb:c=2,reward=mean", seed=3)
    by_object = crnsim.simulate(sc, UCB(c=2.0, reward="mean"), seed=3)
    assert by_spec.policy == by_object.policy == "ucb:c=2,reward=mean"
    assert by_spec.summary() == by_object.summary()
    assert by_spec.summary() != crnsim.simulate(sc, "ucb", seed=3).summary()


def test_labels_of_classes_and_factories() -> None:
    assert label(" aoi:coverage ") == "aoi:coverage"
    assert label(UCB) == "ucb"
    assert label(user_policies.LeastPolled) == "tests.policies.user_policies:LeastPolled"
    plain = user_policies.LeastPolledNoReset()
    assert label(plain) == "tests.policies.user_policies:LeastPolledNoReset"


# --- register and entry points ------------------------------------------------------------


def test_register_a_factory(clean_registry: None) -> None:
    register("First", user_policies.FirstAvailable)
    assert "first" in available()
    policy = resolve("FIRST:skip=1")
    assert isinstance(policy, user_policies.FirstAvailable) and policy.skip == 1
    assert policy.name == "first:skip=1"  # a registered class is named by its name
    register("first", user_policies.FirstAvailable)  # the same again: fine
    with pytest.raises(ConfigError, match="'first' is already registered"):
        register("first", user_policies.LeastPolled)
    register("first", user_policies.LeastPolled, replace=True)
    assert isinstance(resolve("first"), user_policies.LeastPolled)


@pytest.mark.parametrize("name", ["", "a:b", "my.policy", "9lives", "a,b", "with space"])
def test_a_bad_name_is_refused(clean_registry: None, name: str) -> None:
    with pytest.raises(ConfigError, match="policy name"):
        register(name, user_policies.FirstAvailable)


def _dist(site, entry_points: str) -> None:
    """A minimal installed distribution with entry points, as pip leaves it."""
    info = site / "crnsim_user_policies-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crnsim-user-policies\n")
    (info / "entry_points.txt").write_text(entry_points)


def test_entry_points_register_policies(clean_registry, tmp_path, monkeypatch) -> None:
    site = tmp_path / "site"
    site.mkdir()
    (site / "ep_policies.py").write_text(
        "from tests.policies.user_policies import FirstAvailable as Oldest\n"
    )
    _dist(
        site,
        "[crnsim.policies]\n"
        "Oldest = ep_policies:Oldest\n"
        "broken = ep_missing_module:Nope\n"
        "notcallable = ep_policies:__name__\n",
    )
    monkeypatch.syspath_prepend(str(site))
    names = available()
    builtin = [n for n in names if n not in {"oldest", "broken", "notcallable"}]
    assert builtin[:2] == ["aoi", "aoi-journal"] and names[: len(builtin)] == builtin
    assert {"oldest", "broken", "notcallable"} <= set(names)
    assert "ep_missing_module" not in sys.modules  # listed, not loaded
    policy = resolve("OLDEST:skip=2")
    assert policy.skip == 2 and policy.name == "oldest:skip=2"
    with pytest.raises(ConfigError) as info:
        resolve("broken")
    message = str(info.value)
    assert "\n" not in message
    assert "'broken'" in message and "ep_missing_module:Nope" in message
    assert "crnsim.policies" in message
    with pytest.raises(ConfigError, match=r"'notcallable'.*not a policy factory"):
        resolve("notcallable")
    assert type(resolve("aoi")) is AoI  # a broken entry point breaks nothing else


def test_a_registered_name_wins_over_an_entry_point(clean_registry, tmp_path, monkeypatch):
    site = tmp_path / "site"
    _dist(site, "[crnsim.policies]\naoi = tests.policies.user_policies:FirstAvailable\n")
    monkeypatch.syspath_prepend(str(site))
    assert type(resolve("aoi")) is AoI
    assert available().count("aoi") == 1


# --- bad specs ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("foo", "unknown policy 'foo'"),
        ("round_robin", "unknown policy 'round_robin'"),
        ("ucb:k=1", "unknown option 'k'"),
        ("random:c=1", "unknown option 'c' for policy 'random:c=1' (it takes none)"),
        ("ucb:c=abc", "got 'abc'"),
        ("ucb:c=-1", "got -1"),
        ("ucb:reward=max", "'max'"),
        ("aoi:magic", "unknown method 'magic'"),
        ("aoi:age=later", "unknown age 'later'"),
        ("random:x", "takes no bare option 'x'"),
        ("aoi:coverage,hungarian", "'hungarian' must be key=value"),
        ("ucb:c=1,c=2", "'c' given twice"),
        ("aoi:coverage,method=additive", "'method' given twice"),
        ("ucb:c=1,C=2", "'C' given twice"),
        ("ucb:", "nothing after ':'"),
        (":x", "empty policy name"),
        ("ucb:2c=1", "bad option name"),
        ("nosuchmodule:Thing", "neither a registered policy"),
        ("nosuch.module:Thing", "neither a registered policy"),
        ("json:nothing_here", "has no 'nothing_here'"),
        ("json", "unknown policy 'json'"),
        ("json:", "an import path needs module:attr"),
        ("collections:OrderedDict", "collections:OrderedDict is not a policy"),
        ("json:dumps", "json:dumps is not a policy"),
        ("json:__name__", "is not a policy"),
        ("crnsim.policies:AoI:nope=1", "unknown option 'nope'"),
        ("tests.policies.user_policies:FIRST:skip=1", "is a policy object: no options"),
        ("tests.policies.user_policies:FirstAvailable:x", "must be key=value"),
    ],
)
def test_a_bad_spec_is_one_line_naming_it(spec: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        resolve(spec)
    message = str(info.value)
    assert needle in message
    assert repr(spec) in message
    assert "\n" not in message


def test_a_module_that_fails_to_import_is_named(tmp_path, monkeypatch) -> None:
    (tmp_path / "boom_policies.py").write_text("raise RuntimeError('boom')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match=r"cannot import boom_policies: RuntimeError: boom"):
        resolve("boom_policies:Policy")


@pytest.mark.parametrize("thing", [42, None, np.zeros(3), lambda: 3, object])
def test_what_is_not_a_policy_is_refused(thing: object) -> None:
    with pytest.raises(ConfigError, match="has no select"):
        resolve(thing)


def test_make_policy_is_the_registry(clean_registry: None) -> None:
    register("first", user_policies.FirstAvailable)
    assert make_policy("first", skip=1).skip == 1
    assert make_policy("aoi", "additive").name == "aoi:method=additive"
    with pytest.raises(ConfigError, match="applies only to policy 'aoi'"):
        make_policy("first", "coverage")


def test_simulate_accepts_any_spec() -> None:
    sc = crnsim.Scenario(n_cpi=150)
    spec = "tests.policies.user_policies:FirstAvailable:skip=1"
    res = crnsim.simulate(sc, spec, seed=2)
    assert res.policy == spec
    again = crnsim.simulate(sc, user_policies.FirstAvailable(skip=1), seed=2)
    assert res.summary() == again.summary()
    with pytest.raises(ConfigError, match="'ucb:c=x'"):
        crnsim.simulate(sc, "ucb:c=x")


def test_spec_module_doc_example() -> None:
    """The grammar's examples in the registry's doc string resolve."""
    doc = textwrap.dedent(registry.__doc__ or "")
    for spec in ("ucb", "ucb:c=2,reward=mean", "aoi:coverage", "aoi:method=coverage"):
        assert f'"{spec}"' in doc
        resolve(spec)


def test_a_class_attribute_name_labels_class_and_object() -> None:
    class Named(user_policies.FirstAvailable):
        name = "first-available"

    assert label(Named) == label(Named(skip=3)) == "first-available"


def test_option_keys_match_parameters_in_any_case() -> None:
    class Camel(user_policies.FirstAvailable):
        def __init__(self, maxAge: int = 1) -> None:  # a user's camelCase
            self.maxAge = maxAge

    assert resolve(Camel).maxAge == 1
    assert registry.build(Camel, {"MAXAGE": 4}, "camel").maxAge == 4
    assert registry.build(Camel, {"maxAge": 5}, "camel").maxAge == 5
