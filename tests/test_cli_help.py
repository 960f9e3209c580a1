"""Help that stays true: generated from the registries; flags and deprecations."""

import re

import pytest
from typer.testing import CliRunner

from crnsim.cli import app
from crnsim.experiments.suite import SUITE
from crnsim.policies import METHODS, available, register

runner = CliRunner()


def help_text(*command: str) -> str:
    res = runner.invoke(app, [*command, "--help"], terminal_width=200)
    assert res.exit_code == 0, res.output
    return " ".join(re.sub(r"[│╭╮╰╯─]", " ", res.output).split())  # the words, unboxed


@pytest.mark.parametrize("command", ["run", "animate"])
def test_policy_help_lists_every_policy(command):
    text = help_text(command)
    missing = [name for name in available() if name not in text]
    assert not missing, f"{command} --help leaves out {missing}"


def test_help_lists_every_solver_and_suite_scenario():
    assert all(m in help_text("run") for m in METHODS)
    assert all(name in help_text("compare") for name in SUITE)


def test_a_registered_policy_appears_in_a_fresh_help():
    import subprocess
    import sys

    code = (
        "from crnsim.policies import register, Random\n"
        "register('zz-mine', Random)\n"
        "from typer.testing import CliRunner\n"
        "from crnsim.cli import app\n"
        "print(CliRunner().invoke(app, ['run', '--help'], terminal_width=200).output)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "zz-mine" in out.stdout
    assert register  # the same function the child used


def test_trace_has_a_negative_form_and_no_bool_metavar(tmp_path):
    text = help_text("run")
    ours = text.split("--help")[0]  # typer's own --help row shows <bool>; crnsim's flags do not
    assert "--trace" in text and "--no-trace" in text and "<bool>" not in ours.lower()
    out = tmp_path / "o"
    res = runner.invoke(app, ["run", "--n-cpi", "30", "--no-trace", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert not (out / "truth.parquet").exists()


def test_engine_is_hidden_and_warns_in_one_line():
    assert "--engine" not in help_text("run")
    res = runner.invoke(app, ["run", "--n-cpi", "30", "--engine", "numpy"])
    assert res.exit_code == 0, res.output
    warnings = [line for line in res.output.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "--engine is deprecated" in warnings[0]
    quiet = runner.invoke(app, ["run", "--n-cpi", "30"])
    assert "deprecated" not in quiet.output
    bad = runner.invoke(app, ["run", "--n-cpi", "30", "--engine", "fortran"])
    assert bad.exit_code == 2 and "fortran" in bad.output


def test_warmup_and_reproduce_options_are_in_the_help():
    assert "--workers" in help_text("warmup")
    text = help_text("reproduce")
    assert "--policy" in text and "--config" in text
