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


def test_engine_names():
    assert use_kernel("numpy") is False
    with pytest.raises(ConfigError, match="engine"):
        use_kernel("fortran")
