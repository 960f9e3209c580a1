"""Never silent: the first compilation says so, `crnsim warmup` compiles ahead, and a
warm cache is quiet. The compilation itself is replaced by a stand-in here (it takes half a
minute); the stamp, the messages and the CLI around it are real."""

import io
import sys

import pytest
from typer.testing import CliRunner

import crnsim.warmup as warmup
from crnsim.cli import app
from crnsim.status import counter, ensure_compiled, step

runner = CliRunner()


@pytest.fixture
def cold(tmp_path, monkeypatch):
    """A cache folder with no stamp, and a warm-up that records its jobs instead of compiling."""
    import crnsim.engine.jit as jit

    monkeypatch.setattr(jit, "cache_dir", lambda: str(tmp_path / "cache"))
    monkeypatch.setattr(jit, "COMPILED", True)
    jobs: list[str] = []
    monkeypatch.setattr(warmup, "run_job", lambda name: jobs.append(name) or name)
    return jobs


def test_the_stamp_makes_the_cache_warm(cold):
    assert not warmup.is_warm()
    assert warmup.warm_up(1) >= 0.0
    assert cold == list(warmup.JOBS)  # every job, once, in this process
    assert warmup.stamp_path().is_file() and warmup.is_warm()
    assert warmup.warm_up(1) == 0.0 and cold == list(warmup.JOBS)  # warm: nothing again
    warmup.warm_up(1, force=True)
    assert cold == list(warmup.JOBS) * 2


def test_the_stamp_names_numba_python_and_the_keys_of_the_steps(cold):
    from crnsim.engine.cache_keys import kernels_digest

    name = warmup.stamp_path().name
    assert name.startswith("warm-numba")
    python = f"-py{sys.version_info.major}.{sys.version_info.minor}-"
    assert name.endswith(python + kernels_digest())


def test_a_cold_first_run_says_it_compiles_and_a_warm_one_says_nothing(cold, monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    ensure_compiled(workers=1)
    said = err.getvalue()
    assert said.count("\n") == 1 and warmup.COMPILE_MESSAGE in said  # one line, in a log
    assert "1-2 min idle" in said and cold == list(warmup.JOBS)
    ensure_compiled(workers=1)
    assert err.getvalue() == said  # warm: not a word, no work
    assert cold == list(warmup.JOBS)


def test_compiling_quietly_still_compiles(cold, monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    ensure_compiled(enabled=False, workers=1)
    assert err.getvalue() == "" and warmup.is_warm()


def test_steps_and_counters_are_silent_away_from_a_terminal(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    with step("drawing"):
        pass
    with counter("frames", 3) as update:
        update(2)
    assert err.getvalue() == ""


def test_a_step_shows_its_name_at_a_terminal(monkeypatch):
    import rich.console

    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.setattr(rich.console.Console, "is_terminal", property(lambda self: True))
    with step("drawing the figures"):
        pass
    assert "drawing the figures" in err.getvalue()


def test_warmup_command(cold):
    res = runner.invoke(app, ["warmup", "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert warmup.COMPILE_MESSAGE in res.output and "compiled the engine in" in res.output
    said = res.output.splitlines()
    assert len(said) == 2 and float(said[1].split()[4]) < 60  # whole lines; this command's time
    assert warmup.is_warm()
    again = runner.invoke(app, ["warmup"])
    assert again.exit_code == 0 and "compiled already" in again.output
    assert cold == list(warmup.JOBS)  # the second one compiled nothing
    forced = runner.invoke(app, ["warmup", "--workers", "1", "--force"])
    assert forced.exit_code == 0 and cold == list(warmup.JOBS) * 2


def test_warmup_bad_workers_is_one_line_exit_2(cold):
    res = runner.invoke(app, ["warmup", "--workers", "0"])
    assert res.exit_code == 2 and "--workers" in res.output
    assert len(res.output.strip().splitlines()) == 1 and not warmup.is_warm()


def test_a_warm_up_job_runs_for_real():
    # The smallest real job (a Python policy and a traced run): it runs and names itself.
    assert warmup.run_job("python") == "python"
    with pytest.raises(ValueError, match="unknown warm-up job"):
        warmup.run_job("fortran")
