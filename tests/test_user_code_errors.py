"""An error in a user's policy is the user's error: one line naming the class, the method,
the update period and the exception (exit status 1 on the command line, ``--debug`` for
the traceback), and in the Python API a ``crnsim.PolicyError`` with the original chained."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import crnsim
from crnsim.cli import app
from crnsim.errors import ConfigError, PolicyError, UserCodeError, raise_user_error
from crnsim.experiments import Grid, run_grid
from crnsim.policies import Random
from tests.policies import faulty as faulty_source

SC = crnsim.Scenario(n_cpi=60)  # 15 update periods


@pytest.fixture
def faulty(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """The user's module ``faulty`` (tests/policies/faulty.py) on sys.path and PYTHONPATH."""
    site = tmp_path / "user"
    site.mkdir()
    shutil.copy(faulty_source.__file__, site / "faulty.py")
    monkeypatch.syspath_prepend(str(site))
    path = os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    monkeypatch.setenv("PYTHONPATH", path)
    import faulty

    yield faulty
    sys.modules.pop("faulty", None)


def crnsim_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "crnsim", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "80", **(env or {})},
        check=False,
        timeout=600,
    )


@pytest.mark.parametrize(
    ("name", "method", "period", "what", "cause"),
    [
        ("SelectRaises", "select", 3, "raised ValueError: no node fits", ValueError),
        ("SelectExits", "select", 1, "called sys.exit(0)", SystemExit),
        ("SelectStops", "select", 1, "raised StopIteration", StopIteration),
        ("ObserveRaises", "observe", 2, "raised ZeroDivisionError: division by zero", None),
        ("ResetRaises", "reset", None, "raised RuntimeError: cannot reset", RuntimeError),
    ],
)
def test_the_python_api_raises_a_policy_error_naming_the_place(
    faulty, name, method, period, what, cause
) -> None:
    with pytest.raises(PolicyError) as info:
        crnsim.simulate(SC, getattr(faulty, name)(), seed=1)
    exc = info.value
    place = f" in update period {period}" if period is not None else ""
    assert str(exc) == f"faulty.{name}.{method}{place} {what}"
    assert (exc.owner, exc.method, exc.period) == (f"faulty.{name}", method, period)
    assert isinstance(exc, UserCodeError) and isinstance(exc, RuntimeError)
    assert isinstance(exc.__cause__, cause or ZeroDivisionError)


def test_constructor_and_validate_errors_of_a_spec_are_named(faulty) -> None:
    with pytest.raises(PolicyError, match=r"^faulty\.InitRaises\.__init__ raised TypeError"):
        crnsim.simulate(SC, "faulty:InitRaises")
    with pytest.raises(
        PolicyError, match=r"^faulty\.ValidateExits\.validate called sys.exit\(3\)$"
    ):
        crnsim.simulate(SC, "faulty:ValidateExits")
    # Options that do not fit the constructor are the spec's fault, not the code's.
    with pytest.raises(ConfigError, match="'faulty:SelectExits:cod=1'"):
        crnsim.simulate(SC, "faulty:SelectExits:cod=1")


def test_a_bad_selection_names_the_period(faulty) -> None:
    with pytest.raises(PolicyError, match=r"^faulty\.TooFew\.select in update period 4 returned 4"):
        crnsim.simulate(SC, faulty.TooFew())


def test_errors_of_a_users_compiled_kernels_are_named(faulty) -> None:
    with pytest.raises(PolicyError, match=r"^faulty\.KernelsRaise\.kernels raised KeyError"):
        crnsim.simulate(SC, faulty.KernelsRaise())
    with pytest.raises(PolicyError) as info:
        crnsim.simulate(SC, faulty.BlockRaises())
    assert str(info.value) == "faulty.BlockRaises.kernels().block raised ValueError: no draws"


def test_crnsims_own_errors_and_a_real_interrupt_are_not_blamed_on_the_user() -> None:
    for exc in (IndexError("a bug of crnsim"), ConfigError("bad input")):
        with pytest.raises(type(exc)) as info:
            raise_user_error(exc, Random(), "select", 1)  # crnsim's own class
        assert info.value is exc
    # Outside the command line crnsim cannot tell a Ctrl-C from a raised one: it stays one.
    with pytest.raises(KeyboardInterrupt):
        raise_user_error(KeyboardInterrupt(), object(), "select", 1)


def test_a_policy_error_on_a_worker_is_the_same_line(faulty) -> None:
    grid = Grid(SC, [{"capacity": 2}], [faulty.SelectRaises, "aoi"], runs=2, seed=3)
    for workers in (1, 2):
        with pytest.raises(PolicyError) as info:
            run_grid(grid, workers=workers, progress=False)
        assert str(info.value) == (
            "faulty.SelectRaises.select in update period 3 raised ValueError: no node fits"
        )


@pytest.mark.parametrize(
    ("spec", "line"),
    [
        ("faulty:SelectRaises", "faulty.SelectRaises.select in update period 3 raised ValueError"),
        ("faulty:SelectExits", "faulty.SelectExits.select in update period 1 called sys.exit(0)"),
        (
            "faulty:SelectExits:code=3",
            "faulty.SelectExits.select in update period 1 called sys.exit(3)",
        ),
        ("faulty:SelectInterrupts", "faulty.SelectInterrupts.select in update period 1 raised"),
        ("faulty:ObserveRaises", "faulty.ObserveRaises.observe in update period 2 raised"),
        ("faulty:ResetRaises", "faulty.ResetRaises.reset raised RuntimeError: cannot reset"),
        ("faulty:InitRaises", "faulty.InitRaises.__init__ raised TypeError: broken constructor"),
    ],
)
def test_the_command_line_says_it_in_one_line_with_exit_1(faulty, spec, line) -> None:
    res = CliRunner().invoke(app, ["run", "--policy", spec, "--n-cpi", "60"])
    assert res.exit_code == 1, res.output
    message = res.output.strip()
    assert "\n" not in message and "Traceback" not in message, message
    assert message.startswith(f"crnsim: error: {line}")
    assert message.endswith("(--debug for the traceback)")


def test_debug_shows_the_traceback(faulty, monkeypatch: pytest.MonkeyPatch) -> None:
    args = ["run", "--policy", "faulty:SelectRaises", "--n-cpi", "60"]
    for how, env in ((["--debug", *args], "0"), (args, "1"), (args, "yes")):
        monkeypatch.setenv("CRNSIM_DEBUG", env)
        res = CliRunner().invoke(app, how)
        assert res.exit_code == 1, res.output
        assert "Traceback" in res.stderr and 'faulty.py", line' in res.stderr
        assert "raise ValueError" in res.stderr  # the user's own line
        last = res.stderr.strip().splitlines()[-1]
        assert last == (
            "crnsim: error: faulty.SelectRaises.select in update period 3 raised ValueError: "
            "no node fits"
        )
    for env in ("0", ""):
        monkeypatch.setenv("CRNSIM_DEBUG", env)
        plain = CliRunner().invoke(app, args)
        assert plain.exit_code == 1 and "Traceback" not in plain.stderr


@pytest.mark.slow  # crnsim processes and a real Ctrl-C
def test_sys_exit_and_ctrl_c_in_a_policy_at_the_command_line(faulty, tmp_path: Path) -> None:
    out = tmp_path / "o"
    res = crnsim_cli("run", "--policy", "faulty:SelectExits", "--n-cpi", "60", "--out", str(out))
    assert res.returncode == 1 and res.stderr.count("\n") == 1, res.stderr
    assert "called sys.exit(0)" in res.stderr and not out.exists()
    # A real Ctrl-C while the user's select runs is an interrupt, not the policy's error.
    res = CliRunner().invoke(app, ["run", "--policy", "faulty:SelectGetsCtrlC", "--n-cpi", "60"])
    assert (res.exit_code, res.output) == (130, "crnsim: interrupted\n")
    # A sweep on workers: the same line.
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'runs = 2\npolicies = ["faulty:SelectRaises", "aoi"]\n[scenario]\nn_cpi = 60\n'
        "[grid]\ncapacity = [2, 3]\n"
    )
    args = ["sweep", str(sweep), "--out", str(tmp_path / "w"), "--workers", "2"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 1, res.output
    assert res.stderr.strip().splitlines()[-1] == (
        "crnsim: error: faulty.SelectRaises.select in update period 3 raised ValueError: "
        "no node fits (--debug for the traceback)"
    )


def test_a_module_that_exits_as_it_is_imported_is_bad_input(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "exits_on_import.py").write_text("import sys\nsys.exit(4)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    res = CliRunner().invoke(app, ["run", "--policy", "exits_on_import:P", "--n-cpi", "60"])
    assert res.exit_code == 2, res.output
    assert res.output.strip() == (
        "crnsim: error: policy 'exits_on_import:P': cannot import exits_on_import: SystemExit: 4"
    )
    sys.modules.pop("exits_on_import", None)
