"""Every numeric option of a built-in policy has a finite range that keeps its arithmetic
finite: a value outside it (random, NaN, ±inf, huge, a bool, a string) is a one-line
ConfigError naming the option, before anything runs; a value inside it gives finite
weights and a finite run, at the range's edges too."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crnsim import ConfigError, Scenario, simulate
from crnsim.policies import resolve
from crnsim.policies.aoi import QUALITY_MAX, WEIGHT_MAX, weights_into
from crnsim.policies.distributed import ETA_MAX
from crnsim.policies.ucb import C_MAX

PROPERTY = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

#: (policy, option): its range [low, high]; ``open_low``: low itself is refused.
RANGES = {
    ("aoi", "quality"): (0.0, QUALITY_MAX, False),
    ("aoi", "alpha"): (-WEIGHT_MAX, WEIGHT_MAX, False),
    ("aoi", "beta"): (-WEIGHT_MAX, WEIGHT_MAX, False),
    ("aoi", "gamma"): (-WEIGHT_MAX, WEIGHT_MAX, False),
    ("aoi-journal", "quality"): (0.0, QUALITY_MAX, False),
    ("ucb", "c"): (0.0, C_MAX, False),
    ("aoii", "eta"): (0.0, ETA_MAX, True),
}


def outside(low, high, open_low):
    below = st.floats(max_value=low, exclude_max=not open_low, allow_nan=False)
    above = st.floats(min_value=high, exclude_min=True, allow_nan=False)
    return st.one_of(
        below, above, st.sampled_from([math.nan, math.inf, -math.inf, 1e308, high * 1.0001])
    )


@pytest.mark.parametrize(("policy", "option"), sorted(RANGES))
@PROPERTY
@given(data=st.data())
def test_a_value_outside_an_options_range_is_one_line_naming_it(policy, option, data):
    low, high, open_low = RANGES[(policy, option)]
    value = data.draw(outside(low, high, open_low))
    for spec in (f"{policy}:{option}={value!r}", f"{policy}:{option.upper()}={value!r}"):
        with pytest.raises(ConfigError) as err:
            resolve(spec)
        message = str(err.value)
        assert "\n" not in message and f"'{option}'" in message, message


@pytest.mark.parametrize(("policy", "option"), sorted(RANGES))
@pytest.mark.parametrize("value", [True, "big", "1e400"])
def test_an_option_that_is_not_a_number_is_refused(policy, option, value):
    with pytest.raises(ConfigError, match=f"'{option}'"):
        resolve(f"{policy}:{option}={value}")


@pytest.mark.parametrize(("policy", "option"), sorted(RANGES))
@PROPERTY
@given(data=st.data())
def test_a_value_inside_an_options_range_builds(policy, option, data):
    low, high, open_low = RANGES[(policy, option)]
    value = data.draw(st.floats(low, high, exclude_min=open_low))
    assert getattr(resolve(f"{policy}:{option}={value!r}"), option) == value


@PROPERTY
@given(
    quality=st.floats(0.0, QUALITY_MAX),
    weights=st.tuples(*[st.floats(-WEIGHT_MAX, WEIGHT_MAX)] * 3),
    log_sigma=st.lists(st.floats(-26.0, 172.0), min_size=6, max_size=6),
    ages=st.lists(st.floats(0.0, 1e7), min_size=2, max_size=2),
    index=st.integers(0, 3),
)
def test_aoi_weights_stay_finite_over_the_options_range(quality, weights, log_sigma, ages, index):
    """Reported variances lie in about [1e-26, 1e172] m² for every scenario in range; ages are
    at most the CPIs (1e7); the weights W = α̃ I / σ^b are finite for every b in range."""
    m, j = 3, 2
    w, nw = np.empty((m, j)), np.empty(m)
    visibility = np.array([[1, 1], [1, 0], [-1, 1]], dtype=np.int8)
    variances = (10.0 ** np.array(log_sigma)).reshape(m, j)
    alpha, beta, gamma = weights
    weights_into(np.array([True, False, True]), np.array(ages), visibility, variances,
                 alpha, beta, gamma, 1.0, index, quality, 2, w, nw)  # fmt: skip
    assert np.isfinite(w).all() and np.isfinite(nw).all()


@pytest.mark.parametrize(
    "spec",
    [
        f"aoi:quality={QUALITY_MAX},index=whittle",
        f"aoi:quality={QUALITY_MAX},alpha={WEIGHT_MAX},beta=-{WEIGHT_MAX},gamma={WEIGHT_MAX}",
        "aoi:quality=0,method=coverage",
        f"ucb:c={C_MAX}",
        f"aoii:eta={ETA_MAX}",
    ],
)
def test_a_run_at_the_edges_of_the_ranges_is_finite(spec):
    summary = simulate(Scenario(n_cpi=40, variance_scale=1e-3), spec, seed=3).summary()
    assert all(math.isfinite(v) for v in summary.values()), summary
