import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crnsim.simulation import _last_true
from tests.reference import flags_literal


@settings(max_examples=60, deadline=None)
@given(
    n_cpi=st.integers(1, 80),
    m=st.integers(1, 4),
    a_max=st.integers(1, 12),
    p_event=st.floats(0.0, 0.6),
    p_select=st.floats(0.0, 0.6),
    seed=st.integers(0, 2**16),
)
def test_closed_form_flag_equals_algorithm_1(n_cpi, m, a_max, p_event, p_select, seed):
    rng = np.random.default_rng(seed)
    interesting = rng.random((n_cpi, m)) < p_event
    selections = rng.random((n_cpi, m)) < p_select
    selected_at = {n: np.flatnonzero(selections[n]).tolist() for n in range(n_cpi)}
    literal = flags_literal(interesting, selected_at, a_max)
    # The engine's form: raised iff an event after the last selection (strictly before n)
    # and fewer than a_max CPIs ago.
    last_event = _last_true(interesting)
    sel_before = np.vstack((np.full((1, m), -1), _last_true(selections)[:-1]))
    closed = (last_event > sel_before) & (np.arange(n_cpi)[:, None] - last_event < a_max)
    np.testing.assert_array_equal(closed, literal)


def test_flag_sequence_by_hand():
    # a_max = 3: an event at CPI 1 raises the flag for CPIs 1, 2, 3; an event at 5 raises it
    # again, and selection after CPI 6 lowers it at once.
    interesting = np.zeros((10, 1), dtype=bool)
    interesting[[1, 5]] = True
    got = flags_literal(interesting, {6: [0]}, 3)[:, 0]
    assert got.tolist() == [0, 1, 1, 1, 0, 1, 1, 0, 0, 0]
