"""The track-sensitive AoI weights and the five selection methods of ``solve``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from crnsim.errors import ConfigError
from crnsim.policies import METHODS, NOT_VISIBLE, UNKNOWN, VISIBLE, AoI, aoi_weights, make_view
from crnsim.policies.aoi import coverage_value, solve
from crnsim.policies.base import View, random_view, validate_selection
from crnsim.policies.solvers import _coverage_milp
from crnsim.scenario import Scenario

Problem = tuple[np.ndarray, int, np.ndarray | None]

# --- hand-checked examples ----------------------------------------------------------------

# C = 2 on this matrix separates all five methods.
#   row sums: n0 37, n1 34, n2 34, n3 31
FIVE_WAY = np.array(
    [
        [9, 4, 11, 13],
        [8, 1, 15, 10],
        [3, 12, 5, 14],
        [2, 6, 16, 7],
    ],
    dtype=float,
)


def test_five_way_greedy_matching() -> None:
    # largest entry 16 at (3, 2): take node 3, drop column 2; then 14 at (2, 3): node 2
    assert solve(FIVE_WAY, 2, "greedy-matching").tolist() == [3, 2]


def test_five_way_hungarian() -> None:
    # The best assignment is n0→c3 (13), n1→c0 (8), n2→c1 (12), n3→c2 (16), total 49
    # (n2 is the best of c1 and c3, so at most one of 12, 14 is used: every other
    # assignment is ≤ 47). Ranked by assigned weight: n3 16, n0 13, n2 12, n1 8.
    assert solve(FIVE_WAY, 2, "hungarian").tolist() == [3, 0]


def test_five_way_coverage() -> None:
    # f: {0,1} 9+4+15+13=41, {0,2} 9+12+11+14=46, {0,3} 9+6+16+13=44,
    #    {1,2} 8+12+15+14=49, {1,3} 8+6+16+10=40, {2,3} 3+12+16+14=45
    assert solve(FIVE_WAY, 2, "coverage").tolist() == [1, 2]
    assert coverage_value(FIVE_WAY, [1, 2]) == 49


def test_five_way_coverage_greedy() -> None:
    # first the largest row sum, n0 (37); credited [9, 4, 11, 13]; marginal gains then
    # n1: 0+0+4+0 = 4, n2: 0+8+0+1 = 9, n3: 0+2+5+0 = 7, so n2; f = 46 ≥ (1 − 1/e)·49
    assert solve(FIVE_WAY, 2, "coverage-greedy").tolist() == [0, 2]


def test_five_way_additive() -> None:
    # n0 (37), then n1 and n2 tie at 34: the lowest index, n1
    assert solve(FIVE_WAY, 2, "additive").tolist() == [0, 1]
    # with n2 preferred by node weight the tie goes to n2
    assert solve(FIVE_WAY, 2, "additive", node_weight=[1, 0.01, 1, 1]).tolist() == [0, 2]


NEGATIVE = np.array([[-1, -5], [-2, -4], [-3, -3]], dtype=float)


def test_negative_entries() -> None:
    # greedy: the largest entry is −1 at (0, 0); then column 1 only: −4 (n1) vs −3 (n2)
    assert solve(NEGATIVE, 2, "greedy-matching").tolist() == [0, 2]
    # assignments: n0→c0 + n2→c1 = −4 is the best (others −5, −5, −7, −7, −8)
    assert solve(NEGATIVE, 2, "hungarian").tolist() == [0, 2]
    # f: {0,1} −1 + −4 = −5, {0,2} −1 + −3 = −4, {1,2} −2 + −3 = −5: a negative weight
    # still credits its track
    assert solve(NEGATIVE, 2, "coverage").tolist() == [0, 2]
    assert coverage_value(NEGATIVE, [0, 2]) == -4
    # all row sums −6: first pick n0 by index; gains then n1 0+1 = 1, n2 0+2 = 2
    assert solve(NEGATIVE, 2, "coverage-greedy").tolist() == [0, 2]
    # all row sums tie: lowest index, or node weight first when given
    assert solve(NEGATIVE, 2, "additive").tolist() == [0, 1]
    assert solve(NEGATIVE, 2, "additive", node_weight=[0.01, 1, 1]).tolist() == [1, 2]


ONE_TRACK = np.array([[1], [5], [2], [3]], dtype=float)
ONE_TRACK_NW = np.array([1.0, 1.0, 0.01, 1.0])


@pytest.mark.parametrize(
    ("method", "expected"),
    [
        # node 1 takes the only track; fill by node weight: 0 and 3 (1.0) before 2 (0.01)
        ("greedy-matching", [1, 0, 3]),
        ("hungarian", [1, 0, 3]),
        # every subset with node 1 scores 5; the largest Σ node weight is {0, 1, 3}
        ("coverage", [0, 1, 3]),
        # first the row sum 5 (node 1), then all gains 0: node weight, then index
        ("coverage-greedy", [1, 0, 3]),
        # the row sums alone: 5, 3, 2
        ("additive", [1, 3, 2]),
    ],
)
def test_fewer_tracks_than_capacity_fills_by_node_weight(method: str, expected: list[int]) -> None:
    assert solve(ONE_TRACK, 3, method, node_weight=ONE_TRACK_NW).tolist() == expected


@pytest.mark.parametrize("method", METHODS)
def test_no_tracks_selects_by_node_weight(method: str) -> None:
    # available (1.0) nodes 1 and 3 first, then the lowest-index unavailable one
    got = solve(np.zeros((4, 0)), 3, method, node_weight=[0.01, 1, 0.01, 1])
    assert got.tolist() == [1, 3, 0]
    assert solve(np.zeros((4, 0)), 2, method).tolist() == [0, 1]


@pytest.mark.parametrize("method", METHODS)
def test_all_ties_go_to_lowest_index(method: str) -> None:
    assert sorted(solve(np.zeros((3, 3)), 2, method).tolist()) == [0, 1]
    assert solve(np.ones((5, 2)), 1, method).tolist() == [0]


def test_greedy_matching_breaks_ties_row_major() -> None:
    # 5 at (0, 0) and (0, 1): (0, 0) comes first, so column 0 goes and node 2 (4) beats
    # node 1 (0) on column 1. Taking (0, 1) instead would have given [0, 1].
    w = np.array([[5, 5], [5, 0], [0, 4]], dtype=float)
    assert solve(w, 2, "greedy-matching").tolist() == [0, 2]


def test_capacity_above_nodes_returns_all() -> None:
    for method in METHODS:
        assert sorted(solve(FIVE_WAY, 9, method).tolist()) == [0, 1, 2, 3]
        assert solve(FIVE_WAY, 0, method).size == 0


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="'nope'"):
        solve(FIVE_WAY, 2, "nope")
    with pytest.raises(ValueError, match="2-D"):
        solve(np.zeros(3), 2)
    with pytest.raises(ValueError, match="node_weight"):
        solve(FIVE_WAY, 2, node_weight=[1, 1])
    with pytest.raises(ValueError, match="finite"):
        solve(np.array([[np.nan, 1.0]]), 1)
    with pytest.raises(ValueError, match="capacity"):
        solve(FIVE_WAY, -1)


def test_milp_on_hand_example() -> None:
    assert _coverage_milp(FIVE_WAY, 2, np.zeros(4)).tolist() == [1, 2]
    assert _coverage_milp(NEGATIVE, 2, np.zeros(3)).tolist() == [0, 2]


def test_large_coverage_uses_milp_and_is_optimal() -> None:
    # comb(30, 10) is far above the enumeration limit; the answer must beat the greedy one
    rng = np.random.default_rng(7)
    w = rng.random((30, 12))
    exact = solve(w, 10, "coverage")
    greedy = solve(w, 10, "coverage-greedy")
    assert exact.size == 10 and np.unique(exact).size == 10
    assert coverage_value(w, exact) >= coverage_value(w, greedy) - 1e-9


# --- the weights and the policy --------------------------------------------------------------


def _view(available: list[bool], **scenario: float) -> View:
    nan = np.nan
    return make_view(
        t=2,
        cpi=8,
        capacity=1,
        available=np.array(available),
        track_ids=np.array([3, 5, 9], dtype=np.intp),
        ages=np.array([3.0, 8.0, 1.0]),
        visibility=np.array(
            [[VISIBLE, NOT_VISIBLE, UNKNOWN], [UNKNOWN, VISIBLE, NOT_VISIBLE]], dtype=np.int8
        ),
        variances=np.array([[0.5, nan, nan], [nan, 4.0, nan]]),
        scenario=Scenario(n_nodes=2, capacity=1, **scenario),
    )


def test_aoi_weights_hand_checked() -> None:
    view = _view([True, False], alpha=0.5, beta=2.0, gamma=-3.0)
    w, nw = aoi_weights(view)
    # row 0 (available): Δ/σ = 3/0.5 = 6, γ = −3, β = 2
    # row 1 (α = 0.5):  0.5·[β = 2, Δ/σ = 8/4 = 2, γ = −3]
    np.testing.assert_allclose(w, [[6.0, -3.0, 2.0], [1.0, 1.0, -1.5]])
    np.testing.assert_allclose(nw, [1.0, 0.5])
    assert AoI().select(view, np.random.default_rng(0)).tolist() == [0]


def test_aoi_weights_default_table() -> None:
    # α = 0.01, β = 1, γ = −1; node 0 unavailable now
    w, nw = aoi_weights(_view([False, True]))
    np.testing.assert_allclose(w, [[0.06, -0.01, 0.01], [1.0, 2.0, -1.0]])
    np.testing.assert_allclose(nw, [0.01, 1.0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_nodes=st.integers(1, 7), n_tracks=st.integers(0, 6))
def test_aoi_weights_match_definition(seed: int, n_nodes: int, n_tracks: int) -> None:
    rng = np.random.default_rng(seed)
    view = random_view(rng, n_nodes=n_nodes, n_tracks=n_tracks, capacity=2)
    w, nw = aoi_weights(view)
    sc = view.scenario
    for k in range(n_nodes):
        a = 1.0 if view.available[k] else sc.alpha
        assert nw[k] == a
        for j in range(n_tracks):
            v = view.visibility[k, j]
            f = view.ages[j] / view.variances[k, j] if v == VISIBLE else sc.beta
            f = sc.gamma if v == NOT_VISIBLE else f
            assert v in (VISIBLE, NOT_VISIBLE, UNKNOWN)
            assert w[k, j] == pytest.approx(a * f)
    for method in METHODS:
        validate_selection(AoI(method).select(view, rng), view)


def test_aoi_unknown_method_raises_config_error() -> None:
    view = _view([True, True])
    with pytest.raises(ConfigError, match="'bogus'"):
        AoI("bogus").select(view, np.random.default_rng(0))


# --- properties --------------------------------------------------------------------------------


@st.composite
def problems(draw: st.DrawFn, *, low: int = -5, high: int = 10) -> Problem:
    """(W (M, J) with small integer entries, so sums are exact and ties common, C, nw)."""
    m = draw(st.integers(1, 7))
    j = draw(st.integers(0, 6))
    w = draw(hnp.arrays(np.float64, (m, j), elements=st.integers(low, high).map(float)))
    c = draw(st.integers(0, 8))
    nw = draw(st.none() | hnp.arrays(np.float64, (m,), elements=st.sampled_from([1.0, 0.01])))
    return w, c, nw


@settings(max_examples=150, deadline=None)
@given(problem=problems(), method=st.sampled_from(METHODS))
def test_selects_min_c_m_distinct_nodes(problem: Problem, method: str) -> None:
    w, c, nw = problem
    got = solve(w, c, method, node_weight=nw)
    assert got.dtype == np.intp
    assert got.shape == (min(c, w.shape[0]),)
    assert np.unique(got).size == got.size
    assert got.size == 0 or (got.min() >= 0 and got.max() < w.shape[0])
    # deterministic
    assert np.array_equal(got, solve(w, c, method, node_weight=nw))


@settings(max_examples=150, deadline=None)
@given(problem=problems())
def test_coverage_is_optimal_among_methods(problem: Problem) -> None:
    w, c, nw = problem
    best = coverage_value(w, solve(w, c, "coverage", node_weight=nw))
    for method in METHODS:
        assert coverage_value(w, solve(w, c, method, node_weight=nw)) <= best


@settings(max_examples=150, deadline=None)
@given(problem=problems(low=0))
def test_coverage_greedy_guarantee_for_nonnegative_weights(problem: Problem) -> None:
    w, c, nw = problem
    exact = coverage_value(w, solve(w, c, "coverage", node_weight=nw))
    greedy = coverage_value(w, solve(w, c, "coverage-greedy", node_weight=nw))
    assert exact >= greedy >= (1 - 1 / math.e) * exact


@settings(max_examples=100, deadline=None)
@given(problem=problems(), constant=st.integers(-5, 10))
def test_constant_column_leaves_set_functions_unchanged(problem: Problem, constant: int) -> None:
    # Adding one track worth the same to every node shifts f(K) and every row sum by the
    # same amount (and adds no marginal gain after the first pick). Not true of the
    # matching methods, which may spend a pick on the new column.
    w, c, nw = problem
    wider = np.hstack([w, np.full((w.shape[0], 1), float(constant))])
    for method in ("coverage", "coverage-greedy", "additive"):
        a = solve(w, c, method, node_weight=nw)
        b = solve(wider, c, method, node_weight=nw)
        if method == "coverage":  # J == 0 answers in priority order, coverage in index order
            a, b = np.sort(a), np.sort(b)
        assert np.array_equal(a, b), method


@settings(max_examples=100, deadline=None)
@given(problem=problems(), data=st.data())
def test_greedy_matching_ignores_column_order_when_entries_distinct(
    problem: Problem, data: st.DataObject
) -> None:
    w, c, nw = problem
    w = w + np.arange(w.size).reshape(w.shape) * 1e-3  # all entries distinct
    perm = data.draw(st.permutations(range(w.shape[1])))
    a = solve(w, c, "greedy-matching", node_weight=nw)
    b = solve(w[:, list(perm)], c, "greedy-matching", node_weight=nw)
    assert np.array_equal(a, b)


@settings(max_examples=100, deadline=None)
@given(problem=problems())
def test_additive_takes_largest_row_sums(problem: Problem) -> None:
    w, c, nw = problem
    got = solve(w, c, "additive", node_weight=nw)
    sums = w.sum(axis=1)
    assert sums[got].sum() == np.sort(sums)[::-1][: got.size].sum()


@settings(max_examples=40, deadline=None)
@given(
    w=st.integers(1, 6).flatmap(
        lambda m: st.integers(1, 5).flatmap(
            lambda j: hnp.arrays(
                np.float64,
                (m, j),
                elements=st.floats(-2.0, 10.0, allow_nan=False, allow_infinity=False),
            )
        )
    ),
    c=st.integers(1, 6),
)
def test_enumeration_and_milp_agree(w: np.ndarray, c: int) -> None:
    n = min(c, w.shape[0])
    nw = np.ones(w.shape[0])
    by_enum = coverage_value(w, solve(w, n, "coverage", nw))
    by_milp = coverage_value(w, _coverage_milp(w, n, nw))
    # the MILP's tie-breaking bonus may cost at most n·ε, ε = 1e-6·max(1, max|W|)
    slack = n * 1e-6 * max(1.0, float(np.abs(w).max())) + 1e-9
    assert by_enum - slack <= by_milp <= by_enum + 1e-9


def test_incremented_age_reading_adds_one_to_every_age():
    from crnsim.policies.base import random_view

    view = random_view(np.random.default_rng(3), n_nodes=5, n_tracks=6, capacity=2)
    w0, _ = aoi_weights(view)
    w1, _ = aoi_weights(view, age_offset=1.0)
    vis = view.visibility == 1
    scale = np.where(view.available, 1.0, view.scenario.alpha)[:, None]
    np.testing.assert_allclose((w1 - w0)[vis], (scale / view.variances)[vis])
    np.testing.assert_array_equal(w1[~vis], w0[~vis])
    assert AoI(age="incremented").select(view, np.random.default_rng(0)).size == 2
    with pytest.raises(ConfigError, match="age"):
        AoI(age="older").select(view, np.random.default_rng(0))


@settings(max_examples=60, deadline=None)
@given(
    w=st.integers(1, 7).flatmap(
        lambda m: st.integers(1, 7).flatmap(
            lambda j: hnp.arrays(
                np.float64, (m, j), elements=st.sampled_from([-1.0, 0.0, 0.01, 1.0, 2.5, 7.0])
            )
        )
    )
)
def test_hungarian_assignment_is_optimal_like_scipys(w: np.ndarray) -> None:
    """Ties are common (UNKNOWN entries weigh the same): the assignment may differ from
    scipy's, its total weight may not."""
    from scipy.optimize import linear_sum_assignment

    from crnsim.assignment import _assignment

    rows, cols = linear_sum_assignment(w, maximize=True)
    best = w[rows, cols].sum()
    if w.shape[0] <= w.shape[1]:
        col = _assignment(-w)
        assert len(set(col.tolist())) == w.shape[0]
        got = w[np.arange(w.shape[0]), col].sum()
    else:
        node = _assignment(-w.T.copy())
        assert len(set(node.tolist())) == w.shape[1]
        got = w[node, np.arange(w.shape[1])].sum()
    assert got == pytest.approx(best, abs=1e-9)


def test_the_aoi_family_indices_by_hand() -> None:
    from crnsim.policies.aoi import aoi_weights

    # 3 nodes, 1 track of age Δ_j[t − 1] = 3: h = 3, the age at decision time (Kadota et
    # al.'s h_i(k), not one period later); node 0 sees it with σ = 4, the others are unknown.
    view = make_view(t=1, cpi=0, capacity=1, available=np.array([True, True, False]),
                     track_ids=np.array([0]), ages=np.array([3.0]),
                     visibility=np.array([[VISIBLE], [UNKNOWN], [NOT_VISIBLE]], dtype=np.int8),
                     variances=np.array([[4.0], [np.nan], [np.nan]]),
                     scenario=Scenario(n_nodes=3, capacity=1))  # fmt: skip
    p = 1 / 3  # one random node of three includes node 0
    want = {"age": 3.0, "age-squared": 9.0, "max-weight": p * 3 * 5,
            "whittle": p / 2 * 3 * (3 + 2 / p - 1)}  # fmt: skip
    for index, value in want.items():
        w, nw = aoi_weights(view, index=index, quality=0.5)
        assert w[0, 0] == pytest.approx(value / 2.0)  # σ^0.5 = 2
        assert w[1, 0] == 1.0 and w[2, 0] == pytest.approx(0.01 * -1.0)
        assert nw.tolist() == [1.0, 1.0, 0.01]
    w, _ = aoi_weights(view, alpha=0.5, beta=2.0, gamma=-3.0)
    assert w[1, 0] == 2.0 and w[2, 0] == -1.5


@pytest.mark.parametrize("spec, needle", [("aoi:index=oldest", "oldest"),
                                          ("aoi:quality=-1", "quality"),
                                          ("aoi:alpha=nan", "alpha")])  # fmt: skip
def test_bad_family_options_are_named(spec: str, needle: str) -> None:
    from crnsim.policies import resolve

    with pytest.raises(ConfigError, match=needle):
        resolve(spec)


def test_aoi_journal_is_the_preset() -> None:
    from crnsim.policies import resolve

    pol = resolve("aoi-journal")
    assert (pol.index, pol.quality, pol.alpha, pol.beta, pol.gamma) == (
        "age-squared", 0.5, 0.1, 0.5, -0.2)  # fmt: skip
    assert resolve("aoi-journal:coverage").method == "coverage"


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 7), st.integers(0, 7)),
        elements=st.one_of(st.floats(-5, 5), st.just(float("nan")), st.just(-math.inf)),
    ),
    st.data(),
)
def test_greedy_matching_never_repeats_a_node_even_on_nan_or_minus_inf(w, data):
    # solve() refuses such weights; the compiled solver must still never pick an entry
    # that is NaN or −∞ twice over (it used to pick node 0 again when only those were left).
    from crnsim.policies.solvers import Method, solve_into

    n = data.draw(st.integers(1, w.shape[0]))
    out = np.full(n, -1, dtype=np.intp)
    solve_into(int(Method.GREEDY_MATCHING), w, n, np.arange(w.shape[0], dtype=float), out)
    assert sorted(set(out.tolist())) == sorted(out.tolist()) and out.min() >= 0


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 5), st.integers(0, 3)).map(lambda rs: (rs[0], rs[0] + rs[1])),
        elements=st.one_of(st.floats(-5, 5), st.sampled_from([float("nan"), math.inf, -math.inf])),
    )
)
def test_the_assignment_is_optimal_on_finite_costs_and_ends_on_any(cost):
    # NaN or infinite costs made the Hungarian search loop forever; now they count as worse
    # (NaN, +inf) or better (−inf) than every finite cost, and the columns stay distinct.
    from scipy.optimize import linear_sum_assignment

    from crnsim.assignment import _assignment

    col = _assignment(cost)
    assert len(set(col.tolist())) == cost.shape[0] and col.min() >= 0
    if np.isfinite(cost).all():
        rows, cols = linear_sum_assignment(cost)
        got = cost[np.arange(cost.shape[0]), col].sum()
        assert got == pytest.approx(cost[rows, cols].sum(), abs=1e-9)
