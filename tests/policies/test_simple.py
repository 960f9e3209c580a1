"""Random, round-robin and full feedback; make_policy; the conformance check on every policy."""

from __future__ import annotations

import numpy as np
import pytest

from crnsim.errors import ConfigError
from crnsim.policies import (
    METHODS,
    UCB,
    AoI,
    Full,
    Policy,
    Random,
    Reports,
    RoundRobin,
    View,
    check_policy,
    make_policy,
    random_view,
)


def _view(n_nodes: int, capacity: int, seed: int = 0) -> View:
    return random_view(np.random.default_rng(seed), n_nodes=n_nodes, n_tracks=3, capacity=capacity)


def _advance(policy: RoundRobin, view: View) -> list[int]:
    got = policy.select(view, np.random.default_rng(0))
    policy.observe(
        Reports(
            t=view.t,
            selected=got,
            node=np.zeros(0, dtype=np.intp),
            track_id=np.zeros(0, dtype=np.intp),
            variance=np.zeros(0),
            n_tracks=0,
        )
    )
    return got.tolist()


# --- random -------------------------------------------------------------------------------


def test_random_takes_the_smallest_of_m_uniforms() -> None:
    view = _view(9, 4)
    got = Random().select(view, np.random.default_rng(5))
    assert got.dtype == np.intp
    u = np.random.default_rng(5).random(9)
    assert got.tolist() == np.argsort(u, kind="stable")[:4].tolist()


def test_random_is_uniform() -> None:
    # 4000 draws of 2 of 5 nodes: each node is picked Binomial(4000, 0.4) times,
    # sd ≈ 31; a 6-sd band cannot flake and still catches a biased sampler
    rng = np.random.default_rng(12345)
    view, policy = _view(5, 2), Random()
    picks = np.concatenate([policy.select(view, rng) for _ in range(4000)])
    counts = np.bincount(picks, minlength=5)
    assert np.all(np.abs(counts - 1600) < 6 * np.sqrt(4000 * 0.4 * 0.6))


# --- round-robin --------------------------------------------------------------------------


def test_round_robin_cycles() -> None:
    policy, view = RoundRobin(), _view(5, 2)
    policy.reset()
    assert [_advance(policy, view) for _ in range(4)] == [[0, 1], [2, 3], [4, 0], [1, 2]]
    policy.reset()
    assert _advance(policy, view) == [0, 1]


def test_round_robin_select_is_pure_and_works_without_reset() -> None:
    policy, view = RoundRobin(), _view(3, 2)
    assert policy.select(view, np.random.default_rng(0)).tolist() == [0, 1]
    assert policy.select(view, np.random.default_rng(0)).tolist() == [0, 1]
    assert _advance(policy, view) == [0, 1]
    assert _advance(policy, view) == [2, 0]


# --- full ---------------------------------------------------------------------------------


def test_full_selects_every_node() -> None:
    view = _view(6, 6)
    assert Full().select(view, np.random.default_rng(0)).tolist() == [0, 1, 2, 3, 4, 5]


def test_full_below_capacity_prefers_available() -> None:
    view = _view(8, 3, seed=3)
    got = Full().select(view, np.random.default_rng(0))
    available = np.flatnonzero(view.available)
    expected = np.concatenate([available, np.flatnonzero(~view.available)])[:3]
    assert got.tolist() == expected.tolist()


# --- make_policy and conformance ----------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "cls"),
    [("aoi", AoI), ("ucb", UCB), ("random", Random), ("round-robin", RoundRobin), ("full", Full)],
)
def test_make_policy_builds_each(name: str, cls: type) -> None:
    policy = make_policy(name)
    assert isinstance(policy, cls)
    assert isinstance(policy, Policy)
    from crnsim.policies import available

    assert available().count(name) == 1


def test_make_policy_passes_arguments() -> None:
    aoi = make_policy("aoi", method="coverage")
    assert isinstance(aoi, AoI) and aoi.method == "coverage"
    default = make_policy("aoi")
    assert isinstance(default, AoI) and default.method == "greedy-matching"
    ucb = make_policy("ucb", c=2.0, reward="mean")
    assert isinstance(ucb, UCB) and (ucb.c, ucb.reward) == (2.0, "mean")


@pytest.mark.parametrize(
    ("args", "options", "bad"),
    [
        (("foo",), {}, "'foo'"),
        (("round_robin",), {}, "'round_robin'"),
        (("aoi", "magic"), {}, "'magic'"),
        (("ucb", "coverage"), {}, "'coverage'"),
        (("random",), {"c": 1.0}, "'c'"),
        (("aoi",), {"delta": 0.1}, "'delta'"),
        (("ucb",), {"reward": "max"}, "'max'"),
    ],
)
def test_make_policy_errors(args: tuple[str, ...], options: dict[str, object], bad: str) -> None:
    with pytest.raises(ConfigError, match=bad) as info:
        make_policy(*args, **options)
    assert "\n" not in str(info.value)


def test_unknown_policy_message_lists_choices() -> None:
    with pytest.raises(ConfigError) as info:
        make_policy("foo")
    from crnsim.policies import available

    assert str(info.value) == f"unknown policy 'foo' (choose from {', '.join(available())})"
    assert {"aoi", "ucb", "random", "round-robin", "full"} <= set(available())


@pytest.mark.parametrize("name", ["aoi", "ucb", "random", "round-robin", "full"])
def test_check_policy_passes(name: str) -> None:
    check_policy(make_policy(name))


@pytest.mark.parametrize("method", METHODS)
def test_check_policy_passes_every_aoi_method(method: str) -> None:
    check_policy(make_policy("aoi", method=method), n_views=30, seed=1)


def test_policy_names_is_deprecated_and_unchanged() -> None:
    import crnsim.policies

    with pytest.warns(DeprecationWarning, match=r"available\(\)"):
        names = crnsim.policies.POLICY_NAMES
    assert names == ("aoi", "ucb", "random", "round-robin", "full")
    assert "POLICY_NAMES" not in crnsim.policies.__all__
