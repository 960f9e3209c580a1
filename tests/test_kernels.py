import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crnsim
from crnsim import _kernels
from crnsim.errors import ConfigError
from crnsim.nodes import simulate_nodes, use_kernel
from crnsim.simulation import streams
from crnsim.targets import simulate_targets

needs_numba = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")
FIELDS = ("interesting", "snapshot_offsets", "snap_track", "snap_pos", "snap_vel", "snap_cov")


def histories(sc, seed):
    out = []
    for engine in ("numpy", "numba"):
        rng = streams(seed)
        truth = simulate_targets(sc, rng["scene"])
        is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
        out.append(simulate_nodes(sc, truth, is_update, rng["noise"], engine=engine))
    return out


@needs_numba
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n_cpi=st.integers(1, 400),
    n_nodes=st.integers(1, 10),
    process_noise=st.floats(0.0, 1.0),
    dt=st.floats(0.2, 2.0),
    timeout_unit=st.sampled_from(["cpi", "update"]),
    seed=st.integers(0, 2**16),
)
def test_compiled_kernel_is_bit_identical_to_numpy(
    n_cpi, n_nodes, process_noise, dt, timeout_unit, seed
):
    sc = crnsim.Scenario(
        n_cpi=n_cpi, n_nodes=n_nodes, process_noise=process_noise, dt=dt, timeout_unit=timeout_unit
    )
    a, b = histories(sc, seed)
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


@needs_numba
def test_whole_run_is_the_same_on_both_engines():
    sc = crnsim.Scenario(n_cpi=600)
    a = crnsim.simulate(sc, "aoi", seed=4, engine="numpy")
    b = crnsim.simulate(sc, "aoi", seed=4, engine="numba")
    pd.testing.assert_frame_equal(a.errors, b.errors, check_exact=True)
    pd.testing.assert_frame_equal(a.periods, b.periods, check_exact=True)


fc_scenarios = st.fixed_dictionaries(
    {
        "n_nodes": st.integers(1, 9),
        "capacity": st.integers(1, 10),
        "n_cpi": st.integers(1, 300),
        "birth_rate": st.floats(0.0, 0.4),
        "observe_prob": st.floats(0.0, 1.0),
        "update_prob": st.floats(0.05, 1.0),
        "fusion": st.sampled_from(["mean", "information", "covariance-intersection"]),
        "age_unit": st.sampled_from(["update", "cpi"]),
        "between_updates": st.sampled_from(["hold", "predict"]),
        "report_variance": st.sampled_from(["measurement", "filter"]),
        "timeout_unit": st.sampled_from(["cpi", "update"]),
        "initial_scene": st.sampled_from(["steady", "empty"]),
    }
)


@needs_numba
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kw=fc_scenarios,
    policy=st.sampled_from(["aoi", "aoi-incremented", "round-robin", "full"]),
    seed=st.integers(0, 2**20),
)
def test_compiled_fusion_center_is_bit_identical(kw, policy, seed):
    from crnsim.policies import AoI, make_policy

    def make():
        if policy == "aoi-incremented":
            return AoI(age="incremented")
        if policy == "ucb-mean":
            return make_policy("ucb", reward="mean", c=0.7)
        return make_policy(policy)

    sc = crnsim.Scenario(**kw)
    a = crnsim.simulate(sc, make(), seed=seed, engine="numpy")
    b = crnsim.simulate(sc, make(), seed=seed, engine="numba")
    for name in ("periods", "errors", "peaks", "nodes"):
        pd.testing.assert_frame_equal(getattr(a, name), getattr(b, name), check_exact=True)


def test_policies_without_a_compiled_form_use_python():
    from crnsim.policies import UCB, AoI, Random
    from crnsim.simulation import compiled_policy

    assert compiled_policy(AoI()) is not None
    assert compiled_policy(UCB()) is not None and compiled_policy(Random()) is not None
    for other in (AoI(method="hungarian"), AoI(method="additive"), AoI(method="coverage")):
        assert compiled_policy(other) is None

    class Mine(AoI):
        pass

    assert compiled_policy(Mine()) is None  # a subclass may change behaviour


def test_engine_names():
    assert use_kernel("numpy") is False
    with pytest.raises(ConfigError, match="engine"):
        use_kernel("fortran")
