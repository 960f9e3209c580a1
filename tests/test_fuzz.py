"""Issue 13, item 8: random Scenario values, TOML documents and grids, fed to the API and to
the command line (in-process). Every outcome is a successful run or a one-line error with exit
status 2 and nothing written; never a traceback. Bounded example counts keep it to seconds."""

import json
import math
import os

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import crnsim
from crnsim import ConfigError, Scenario
from crnsim.cli import app
from crnsim.experiments import load_sweep
from crnsim.limits import estimate_bytes

runner = CliRunner()
FIELDS = sorted(Scenario.fields())
FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,  # the same examples in every CI run: a failure reproduces, never flakes
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

#: Values an attacker would try: NaN, ±inf, huge, tiny, negative, wrong types.
values = st.one_of(
    st.integers(-(10**20), 10**20),
    st.sampled_from([0, 1, 2, -1, 10**12, 2**63, 2**64]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e-300, 1e300, -0.0, 0.5, 1.0]),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(["steady", "empty", "mean", "cpi", "update", "hold", "predict", "15"]),
    st.lists(st.integers(0, 5), max_size=2),
)
small_values = st.one_of(values, st.integers(1, 5), st.floats(0.0, 1.0))


def toml_value(v):
    """A TOML literal of a Python value (the test writes its own documents)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


def one_line_error(res):
    assert "Traceback" not in res.output, res.output
    assert "Warning" not in res.output, res.output  # a run prints its table, no noise
    if res.exit_code == 0:
        return False
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("crnsim: error: "), res.output
    return True


@FUZZ
@given(st.dictionaries(st.sampled_from(FIELDS), values, max_size=3), st.integers(0, 2**64 - 1))
def test_the_api_runs_or_says_why_in_one_line(fields, seed):
    try:
        sc = Scenario(**fields)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("field ")
        return
    sc = sc.replace(n_cpi=min(sc.n_cpi, 40))
    if estimate_bytes(sc) > 64 * 2**20:  # feasible but too slow for a unit test
        return
    result = crnsim.simulate(sc, seed=seed)
    assert len(result.periods) <= sc.n_cpi


@FUZZ
@given(
    st.dictionaries(st.sampled_from(FIELDS), small_values, max_size=3),
    st.sampled_from(["", "[scenario]\n"]),
    st.one_of(st.none(), st.text(max_size=40)),
)
def test_the_command_line_runs_a_random_config_or_says_why(tmp_path_factory, fields, table, raw):
    tmp = tmp_path_factory.mktemp("c")
    cfg = tmp / "c.toml"
    if raw is not None:
        cfg.write_text(raw)
    else:
        cfg.write_text(table + "".join(f"{k} = {toml_value(v)}\n" for k, v in fields.items()))
    out = tmp / "o"
    res = runner.invoke(app, ["run", "--config", str(cfg), "--n-cpi", "30", "--out", str(out)])
    if one_line_error(res):
        assert not out.exists()
        assert sorted(os.listdir(tmp)) == ["c.toml"]
    else:
        assert (out / "periods.parquet").is_file()


grid_lists = st.lists(small_values, min_size=0, max_size=3)

#: The most simulations, and the most memory per run, of a sweep this test runs to the end.
MAX_FUZZ_SIMULATIONS = 24
MAX_FUZZ_BYTES = 64 * 2**20


def too_long_to_run(sweep):
    """True for a sweep file that is valid but too long for a unit test: more than
    MAX_FUZZ_SIMULATIONS runs, or a run of more than MAX_FUZZ_BYTES or 200 CPIs. Any file
    the loader refuses is run (the command line must refuse it in one line)."""
    try:
        grid = load_sweep(sweep)
        grid.validate()
        scenarios = [grid.scenario(i) for i in range(len(grid.points))]
    except ConfigError:
        return False
    return grid.n_simulations > MAX_FUZZ_SIMULATIONS or any(
        sc.n_cpi > 200 or estimate_bytes(sc) > MAX_FUZZ_BYTES for sc in scenarios
    )


#: Sweeps the loader accepts (so that the test also runs some to the end), and attacks.
valid_grids = st.dictionaries(
    st.sampled_from(["capacity", "mean_targets", "n_nodes"]),
    st.lists(st.integers(1, 5), min_size=1, max_size=2, unique=True),
    min_size=1,
    max_size=2,
)
valid_policies = st.lists(
    st.sampled_from(["aoi", "random", "ucb:c=2", "aoi:coverage"]),
    min_size=1,
    max_size=2,
    unique=True,
)


@pytest.mark.slow
@FUZZ
@given(
    st.one_of(valid_grids, st.dictionaries(st.sampled_from(FIELDS), grid_lists, max_size=2)),
    st.one_of(st.integers(1, 2), st.integers(-2, 2), values),
    st.one_of(st.integers(0, 3), values),
    st.one_of(
        valid_policies,
        st.lists(st.sampled_from(["aoi", "random", "ucb", "nope", "aoi:coverage", ""]), max_size=2),
        values,
    ),
)
def test_the_command_line_runs_a_random_grid_or_says_why(
    tmp_path_factory, grid, runs, seed, policies
):
    tmp = tmp_path_factory.mktemp("s")
    body = [f"runs = {toml_value(runs)}", f"seed = {toml_value(seed)}"]
    body.append(f"policies = {toml_value(policies)}")
    body.append("[scenario]")
    if "n_cpi" not in grid:
        body.append("n_cpi = 30")
    body.append("[grid]")
    body += [f"{k} = {toml_value(v)}" for k, v in grid.items()]
    sweep = tmp / "s.toml"
    sweep.write_text("\n".join(body) + "\n")
    out = tmp / "o"
    if too_long_to_run(sweep):
        event("valid but too long to run here")
        return  # a valid but long sweep (up to 100,000 runs are allowed): not for a unit test
    res = runner.invoke(app, ["sweep", str(sweep), "--out", str(out), "--workers", "1"])
    if one_line_error(res):
        event("refused in one line")
        assert not out.exists()
        assert sorted(os.listdir(tmp)) == ["s.toml"]
    else:
        event("ran")
        assert (out / "runs.parquet").is_file()


def bounds(name):
    """The (lowest, highest) value a Scenario field accepts, from its declared range."""
    lo = hi = None
    for m in Scenario.fields()[name].metadata:
        lo = getattr(m, "ge", None) if getattr(m, "ge", None) is not None else lo
        hi = getattr(m, "le", None) if getattr(m, "le", None) is not None else hi
    return lo, hi


NUMERIC = [n for n in FIELDS if Scenario.fields()[n].annotation in (int, float)]


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(NUMERIC), st.booleans()), max_size=4), st.integers(0, 9))
def test_scenarios_at_the_ends_of_every_range_run_or_say_why(ends, seed):
    fields = {}
    for name, high in ends:
        lo, hi = bounds(name)
        value = hi if high else lo
        if value is not None:
            fields[name] = value
    fields["n_cpi"] = min(fields.get("n_cpi", 40), 40)
    try:
        sc = Scenario(**fields)
    except ConfigError as exc:  # a combination out of range (speed_min > speed_max, N̄ > 1e7)
        assert "\n" not in str(exc)
        return
    if estimate_bytes(sc) > 64 * 2**20:
        return
    result = crnsim.simulate(sc, seed=seed)
    assert len(result.periods) <= sc.n_cpi
