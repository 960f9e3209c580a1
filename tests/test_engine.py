"""The engine as a whole: one implementation, the same results however it is driven."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crnsim
from crnsim.errors import ConfigError
from crnsim.node_history import simulate_nodes
from crnsim.policies import UCB, AoI, Full, Random, RoundRobin
from crnsim.simulation import simulate_group, streams
from crnsim.targets import simulate_targets

FIELDS = (
    "interesting",
    "last_event",
    "snapshot_offsets",
    "snap_track",
    "snap_pos",
    "snap_vel",
    "snap_cov",
)


def history(sc, seed, block_cpis):
    rng = streams(seed)
    truth = simulate_targets(sc, rng["scene"])
    is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
    return simulate_nodes(sc, truth, is_update, rng["noise"], block_cpis=block_cpis)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n_cpi=st.integers(1, 300),
    n_nodes=st.integers(1, 10),
    process_noise=st.floats(0.0, 1.0),
    dt=st.floats(0.2, 2.0),
    timeout_unit=st.sampled_from(["cpi", "update"]),
    block=st.integers(1, 97),
    seed=st.integers(0, 2**16),
)
def test_node_stage_does_not_depend_on_the_block_size(
    n_cpi, n_nodes, process_noise, dt, timeout_unit, block, seed
):
    sc = crnsim.Scenario(
        n_cpi=n_cpi, n_nodes=n_nodes, process_noise=process_noise, dt=dt, timeout_unit=timeout_unit
    )
    whole, blocked = history(sc, seed, n_cpi), history(sc, seed, block)
    for f in FIELDS:
        assert np.array_equal(getattr(whole, f), getattr(blocked, f)), f


@pytest.mark.parametrize("block", [1, 13, None])
def test_a_run_does_not_depend_on_the_block_size(block):
    sc = crnsim.Scenario(n_cpi=500)
    (a,) = simulate_group([sc], ["aoi"], 3, block_cpis=block)
    b = crnsim.simulate(sc, "aoi", seed=3)
    assert a.periods.equals(b.periods) and a.errors.equals(b.errors) and a.peaks.equals(b.peaks)


def test_a_group_equals_its_members_run_alone():
    sc = crnsim.Scenario(n_cpi=400)
    members = [sc, sc.replace(capacity=2), sc.replace(fusion="information"), sc]
    policies = ["aoi", "ucb", "random", AoI(method="coverage")]
    for got, sc_i, pol in zip(simulate_group(members, policies, 9), members, policies, strict=True):
        alone = crnsim.simulate(
            sc_i, AoI(method="coverage") if isinstance(pol, AoI) else pol, seed=9
        )
        assert got.periods.equals(alone.periods), pol
        assert got.errors.equals(alone.errors), pol


def test_a_group_refuses_scenarios_with_different_networks():
    sc = crnsim.Scenario(n_cpi=50)
    with pytest.raises(ValueError, match="FC_FIELDS"):
        simulate_group([sc, sc.replace(n_nodes=4)], ["aoi", "aoi"], 0)


class Reuser:
    """Returns one array, rewritten in place every period (valid, and a trap)."""

    def __init__(self):
        self.out = np.zeros(2, dtype=np.intp)

    def select(self, view, rng):
        self.out[:] = [view.t % view.n_nodes, (view.t + 1) % view.n_nodes]
        return self.out


def test_the_record_copies_what_a_policy_returns():
    res = crnsim.simulate(crnsim.Scenario(n_cpi=200, capacity=2), Reuser(), seed=1)
    t = res.periods["t"].to_numpy()
    want = np.column_stack((t % 15, (t + 1) % 15)).tolist()
    assert res.periods["selected"].tolist() == want
    assert res.nodes["times_selected"].sum() == 2 * len(t)


class Bad:
    def __init__(self, answer):
        self.answer = answer

    def select(self, view, rng):
        return self.answer


@pytest.mark.parametrize(
    "answer, needle",
    [
        ([0, 0], "repeated"),
        ([0, 99], "outside"),
        ([0], "expected capacity"),
        ([0.5, 1.5], "integers"),
    ],
)
def test_a_bad_selection_is_named(answer, needle):
    with pytest.raises(RuntimeError, match=needle):
        crnsim.simulate(crnsim.Scenario(n_cpi=50, capacity=2), Bad(answer), seed=0)


def test_engine_names_are_deprecated():
    import warnings

    with pytest.warns(DeprecationWarning, match="engine is deprecated") as caught:
        crnsim.simulate(crnsim.Scenario(n_cpi=20), engine="numpy")
    assert caught[0].filename == __file__  # it names the caller's line
    with pytest.raises(ConfigError, match="fortran"):
        crnsim.simulate(crnsim.Scenario(n_cpi=20), engine="fortran")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no engine given: no warning
        crnsim.simulate(crnsim.Scenario(n_cpi=20))


def test_names_that_moved_warn_and_still_work():
    import crnsim.node_history
    import crnsim.nodes

    with pytest.warns(DeprecationWarning, match="moved to crnsim.node_history.join_blocks"):
        moved = crnsim.nodes.join_blocks
    assert moved is crnsim.node_history.join_blocks


def test_the_record_grows_as_needed_with_the_same_results(monkeypatch):
    from crnsim import fusion_center

    sc = crnsim.Scenario(n_cpi=1500)
    roomy = crnsim.simulate(sc, "aoi", seed=2)
    small = fusion_center.new_record
    monkeypatch.setattr(fusion_center, "new_record", lambda u, c, m, cap: small(u, c, m, 1))
    tight = crnsim.simulate(sc, "aoi", seed=2)  # starts with room for 16 rows, then doubles
    assert tight.errors.equals(roomy.errors) and tight.peaks.equals(roomy.peaks)
    assert len(roomy.errors) > 1000


SCRIPT = """
import json, sys
import crnsim
rows = {}
for pol in ["aoi", "aoi:hungarian", "ucb", "random", "round-robin"]:
    name, _, method = pol.partition(":")
    from crnsim.policies import make_policy
    res = crnsim.simulate(crnsim.Scenario(n_cpi=120, n_nodes=6, capacity=2),
                          make_policy(name, method or None), seed=4)
    rows[pol] = [res.periods["selected"].tolist(), res.errors["error"].round(9).tolist()]
print(json.dumps(rows))
"""


def _run_script(env_extra, pythonpath=None):
    env = {**os.environ, **env_extra}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return out.stdout, out.stderr


@pytest.mark.slow
def test_the_pure_python_form_gives_the_same_results():
    compiled, _ = _run_script({})
    python, _ = _run_script({"NUMBA_DISABLE_JIT": "1"})
    assert compiled == python


@pytest.mark.slow
def test_a_numba_that_cannot_be_imported_is_one_line_and_a_fallback(tmp_path):
    fake = tmp_path / "numba"
    fake.mkdir()
    (fake / "__init__.py").write_text(
        textwrap.dedent('raise ImportError("Numba needs NumPy 2.3 or less. Got NumPy 9.0.")')
    )
    compiled, _ = _run_script({})
    python, err = _run_script({"PYTHONWARNINGS": "default"}, pythonpath=str(tmp_path))
    assert compiled == python
    lines = [line for line in err.splitlines() if "numba" in line.lower()]
    assert len(lines) == 1 and "could not be imported" in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("make", [AoI, lambda: AoI(method="hungarian"), lambda: UCB(c=2.0),
                                  Random, RoundRobin, Full])  # fmt: skip
def test_an_episode_stepped_from_outside_reproduces_simulate(make):
    from crnsim.engine.episode import Episode

    sc = crnsim.Scenario(n_cpi=500)
    ref = crnsim.simulate(sc, make(), seed=8)
    pol, rng = make(), streams(8)["policy"]
    if hasattr(pol, "reset"):
        pol.reset()
    ep = Episode(sc.replace(capacity=15) if isinstance(pol, Full) else sc, 8)
    view = ep.reset()
    while view is not None:
        view = ep.step(pol.select(view, rng))
        if hasattr(pol, "observe"):
            pol.observe(ep.reports())
    res = ep.result()
    assert res.periods.equals(ref.periods) and res.errors.equals(ref.errors)
    with pytest.raises(RuntimeError, match="last period"):
        ep.step([0])
