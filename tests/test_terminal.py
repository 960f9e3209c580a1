"""What stands between the command line and the terminal: a narrow or bogus COLUMNS, a closed
or full stdout, a terminal that is not UTF-8, usage errors, Ctrl-C during start-up, and
options that contradict each other or cannot be met."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from crnsim.cli import app
from crnsim.cli_guard import SafeStream, fix_columns
from crnsim.errors import ConfigError

RUN = ["run", "--n-cpi", "60"]


def crnsim_cli(*args: str, env: dict[str, str] | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "crnsim", *args],
        capture_output="stdout" not in kw,
        text=True,
        env={**os.environ, "COLUMNS": "80", **(env or {})},
        check=False,
        timeout=600,
        **kw,
    )


@pytest.mark.parametrize(
    ("columns", "read"), [("0", "80"), ("-5", "80"), ("39", "80"), ("wide", "80"), ("40", "40")]
)
def test_columns_below_40_or_not_a_number_count_as_80(monkeypatch, columns, read) -> None:
    monkeypatch.setenv("COLUMNS", columns)
    fix_columns()
    assert os.environ["COLUMNS"] == read


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_columns_0_prints_the_table() -> None:
    res = crnsim_cli(*RUN, env={"COLUMNS": "0"})  # printed nothing, exit 0
    assert res.returncode == 0 and res.stderr == "", res.stderr
    lines = res.stdout.splitlines()
    assert any(line.split()[:1] == ["aoi"] for line in lines), res.stdout  # the table's row
    assert max(map(len, lines)) <= 80


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_a_closed_stdout_ends_the_output_quietly_and_the_work_goes_on(tmp_path: Path) -> None:
    out = tmp_path / "o"
    read, write = os.pipe()
    os.close(read)  # `| head -1` that has gone: every write is EPIPE
    try:
        res = crnsim_cli(*RUN, "--out", str(out), stdout=write, stderr=subprocess.PIPE)
    finally:
        os.close(write)
    assert (res.returncode, res.stderr) == (0, "")
    assert (out / "periods.parquet").is_file()


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_a_full_stdout_is_one_line_naming_stdout_not_out(tmp_path: Path) -> None:
    out = tmp_path / "o"
    with open("/dev/full", "w") as full:
        res = crnsim_cli(*RUN, "--out", str(out), stdout=full, stderr=subprocess.PIPE)
    assert res.returncode == 1
    assert res.stderr == "crnsim: error: cannot write to stdout: no space left on device\n"
    assert (out / "periods.parquet").is_file()  # the results are written all the same


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_a_terminal_that_is_not_utf8_gets_ascii() -> None:
    res = crnsim_cli(*RUN, env={"PYTHONIOENCODING": "ascii", "LC_ALL": "C"})  # failed on Δ
    assert res.returncode == 0 and res.stderr == "", res.stderr
    assert "M = 15, C = 5" in res.stdout and "aoi" in res.stdout
    assert "D" in res.stdout and "Δ" not in res.stdout  # the age's Δ, in ASCII


@pytest.mark.parametrize("encoding", ["ascii", "latin-1", "cp1252"])
def test_the_safe_stream_writes_what_the_encoding_can_hold(encoding: str) -> None:
    raw = io.BytesIO()
    stream = SafeStream(io.TextIOWrapper(raw, encoding=encoding))
    stream.write("mean age Δ ≥ 2 – ok · 5×\n")
    stream.flush()
    assert raw.getvalue().decode(encoding) == "mean age D >= 2 - ok - 5x\n"
    assert SafeStream(io.TextIOWrapper(io.BytesIO(), encoding="utf-8")).ascii is False


def test_the_safe_stream_keeps_the_first_failure_and_never_raises() -> None:
    class Full(io.StringIO):
        def write(self, text: str) -> int:
            raise OSError(28, "No space left on device")

    stream = SafeStream(Full())
    assert stream.write("a") == 1 and stream.write("b") == 1
    stream.flush()
    assert isinstance(stream.error, OSError) and stream.error.errno == 28


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--bogus"], "no such option: --bogus"),
        (["run", "--n-cpi", "abc"], "invalid value for '--n-cpi'"),
        (["nosuch"], "no such command 'nosuch'"),
        (["run", "--trace", "true"], "unexpected extra argument"),
        (["animate"], "missing argument 'file'"),
    ],
)
def test_a_usage_error_is_one_line_with_exit_2(args, needle) -> None:
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    message = res.output.strip()
    assert "\n" not in message and "╭" not in message and "Usage" not in message, message
    assert message.startswith("crnsim: error: ") and needle in message
    assert message.endswith("--help)")


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_ctrl_c_during_start_up_is_one_line_and_exit_130() -> None:
    # The crnsim command as it imports crnsim (argv[0] is "crnsim"), before the CLI runs.
    code = (
        "import os, signal, sys, time; sys.argv[0] = 'crnsim'; import crnsim; "
        "os.kill(os.getpid(), signal.SIGINT); time.sleep(30); print('not interrupted')"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=60
    )
    assert (res.returncode, res.stderr, res.stdout) == (130, "crnsim: interrupted\n", "")


@pytest.mark.slow  # a crnsim process with a real stdout, terminal or signal
def test_a_program_importing_crnsim_keeps_its_ctrl_c() -> None:
    code = "import signal, crnsim; print(signal.getsignal(2) is signal.default_int_handler)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "True"


@pytest.mark.parametrize(
    ("command", "module", "most", "default"),
    [
        ("compare", "crnsim.experiments.compare", 5, 50),
        ("reproduce", "crnsim.paper.reproduce", 4, 100),
    ],
)
def test_quick_with_runs_says_which_wins(monkeypatch, command, module, most, default) -> None:
    import importlib

    asked: list[int] = []

    def stop(out, *, runs, quick, **kw):
        asked.append(runs)
        raise ConfigError("stopped by the test")

    monkeypatch.setattr(importlib.import_module(module), f"run_{command}", stop)
    note = f"crnsim: note: --quick runs {most} runs, not --runs 100; drop --quick for 100"
    for args, noted in [
        (["--quick", "--runs", "100"], True),
        (["--quick", "--runs", "3"], False),  # fewer: honoured
        (["--quick"], False),
        (["--runs", "100"], False),
    ]:
        res = CliRunner().invoke(app, [command, *args])
        assert res.exit_code == 2 and "stopped by the test" in res.output
        assert (note in res.output) is noted, (args, res.output)
    assert asked == [100, 3, default, 100]


@pytest.mark.parametrize("frames", ["0", "-1"])
def test_animate_frames_must_be_at_least_1(tmp_path: Path, frames: str) -> None:
    gif = tmp_path / "a.gif"
    res = CliRunner().invoke(app, ["animate", str(gif), "--n-cpi", "60", "--frames", frames])
    assert res.exit_code == 2, res.output
    assert (
        res.output.strip() == f"crnsim: error: animate: --frames must be at least 1, got {frames}"
    )
    assert not gif.exists()


def test_animate_frames_in_the_api(tmp_path: Path) -> None:
    import crnsim
    from crnsim.animation import _frames, animate

    for bad in (0, -1, True, 1.5):
        with pytest.raises(ConfigError, match="--frames must be at least 1"):
            animate(tmp_path / "a.gif", crnsim.Scenario(n_cpi=60), max_frames=bad)
    res = crnsim.simulate(crnsim.Scenario(n_cpi=60), trace=True)
    assert len(_frames(res, 1)) == 1  # one frame: the first period
    assert len(_frames(res, None)) == len(res.periods)
    with pytest.raises(ConfigError):
        _frames(res, 0)  # was every frame
