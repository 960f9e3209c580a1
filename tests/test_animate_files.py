"""``crnsim animate FILE``: an existing FILE is replaced only with --force; the path is checked
before the run; a failed, interrupted or killed animation leaves nothing behind (the file is
written unnamed and named only when whole), and an older FILE stays as it was."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap

import pytest
from typer.testing import CliRunner

import crnsim.simulation
from crnsim.animation import _GifWriter
from tests.cli_checks import cli, refused

runner = CliRunner()
TINY = ["--n-cpi", "40", "--frames", "2", "--fps", "4"]


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation starts."""

    def boom(*args, **kwargs):
        raise AssertionError("the run started before the path was checked")

    monkeypatch.setattr(crnsim.simulation, "simulate", boom)


def test_an_existing_file_is_replaced_only_with_force(tmp_path, no_run):
    out = tmp_path / "mine.gif"
    out.write_bytes(b"the user's own file")
    refused(cli("animate", out, *TINY), "exists", "--force")
    assert out.read_bytes() == b"the user's own file"


def test_force_replaces_an_existing_file(tmp_path):
    out = tmp_path / "mine.gif"
    out.write_bytes(b"the user's own file")
    assert cli("animate", out, *TINY, "--force").exit_code == 0
    assert out.read_bytes()[:6] == b"GIF89a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.gif"]


@pytest.mark.parametrize("kind", ["folder", "fifo", "under-a-file", "proc", "frames0", "frames-1"])
def test_a_bad_path_or_frames_is_refused_before_the_run(kind, tmp_path, no_run):
    out, extra, words = tmp_path / "a.gif", [], []
    if kind == "folder":
        out.mkdir()
        words = ["is a folder"]
    elif kind == "fifo":
        os.mkfifo(out)
        extra, words = ["--force"], ["not a regular file"]
    elif kind == "under-a-file":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "a.gif"
        words = ["not a folder"]
    elif kind == "proc":
        out, words = "/proc/self/a.gif", ["system folder"]
    else:
        extra, words = ["--frames", kind.removeprefix("frames")], ["--frames must be at least 1"]
    refused(cli("animate", out, "--n-cpi", "40", *extra), *words)


def test_a_run_without_update_periods_is_one_line(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text("update_prob = 0.0\n")
    refused(cli("animate", tmp_path / "a.gif", "--n-cpi", "5", "--config", config), "no update")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def half_written(exc):
    """A GIF writer's finish that writes half a file, then fails with ``exc``."""

    def finish(self):
        with open(self.outfile, "wb") as f:
            f.write(b"GIF89a half")
        raise exc

    return finish


@pytest.mark.parametrize(
    "exc", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()]
)
def test_a_failed_or_interrupted_animation_leaves_nothing(exc, tmp_path, monkeypatch):
    monkeypatch.setattr(_GifWriter, "finish", half_written(exc))
    old = tmp_path / "old.gif"
    old.write_bytes(b"older animation")
    for out, extra in ((tmp_path / "new.gif", []), (old, ["--force"])):
        res = cli("animate", out, *TINY, *extra)
        if isinstance(exc, OSError):
            refused(res, "cannot write", "no space left")
        else:
            # 130, or 1 where the interrupt is raised in a user's frame (this test's finish)
            assert res.exit_code in (1, 130), res.output
        assert sorted(p.name for p in tmp_path.iterdir()) == ["old.gif"]
        assert old.read_bytes() == b"older animation"


@pytest.mark.slow  # a crnsim process, killed for real
def test_a_killed_animation_leaves_nothing(tmp_path):
    old = tmp_path / "old.gif"
    old.write_bytes(b"older animation")
    code = textwrap.dedent(
        f"""
        import os, signal, sys
        from crnsim.animation import _GifWriter
        def finish(self):
            with open(self.outfile, "wb") as f:
                f.write(b"GIF89a half")
            os.kill(os.getpid(), signal.SIGKILL)
        _GifWriter.finish = finish
        from crnsim.cli import main
        sys.argv = ["crnsim", "animate", {str(old)!r}, "--force", *{TINY!r}]
        main()
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300)
    assert proc.returncode == -9, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.gif"]  # no .tmp.gif
    assert old.read_bytes() == b"older animation"
