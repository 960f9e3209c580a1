"""The command line as the tests drive it: ``cli(...)`` in this process, and ``refused``, the
check that a command was bad input (exit status 2, one line naming what is wrong)."""

from __future__ import annotations

from typing import Any

from typer.testing import CliRunner

from crnsim.cli import app

runner = CliRunner()


def cli(*args: Any) -> Any:
    """``crnsim ARGS`` in this process; its result (``exit_code``, ``output``)."""
    return runner.invoke(app, [str(a) for a in args])


def refused(res: Any, *words: str) -> None:
    """Exit status 2, one line naming what is wrong (each of ``words``), no traceback."""
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("crnsim: error: "), res.output
    assert "Traceback" not in res.output
    for word in words:
        assert word in lines[0], res.output
