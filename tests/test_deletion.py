"""Issue 25: crnsim deletes only what it wrote, there. Staging folders are matched exactly and
removed only when their marker says they are a stale stage of this folder; manifest entries
are plain names, and a listed file is deleted only if it is still the one crnsim wrote; the
task store is cleared file by file, never through a link; a lock is a regular file."""

import errno
import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest
from typer.testing import CliRunner

from crnsim import ConfigError
from crnsim.io import check_output, results_folder
from crnsim.ownership import (
    MARKER,
    clear_store,
    is_stage_name,
    remove_listed,
    stage_prefix,
    unchanged,
)
from tests.cli_checks import cli, refused

runner = CliRunner()
SWEEP = 'runs = 1\nseed = 1\npolicies = ["aoi"]\n[scenario]\nn_cpi = 80\n[grid]\ncapacity = [2]\n'


def ran(res):
    assert res.exit_code == 0, res.output
    return res


def holder(code, out):
    """A child process that runs ``code`` with ``folder`` (results_folder(out)) and ``stage``,
    prints 'ready' and waits for a line on stdin; returns it once it is ready."""
    script = textwrap.dedent(
        f"""
        import sys
        from pathlib import Path
        from crnsim.io import results_folder
        with results_folder({str(out)!r}) as folder:
            stage = folder.stage()
            (stage / "periods.parquet").write_bytes(b"half")
            print("ready", flush=True)
            sys.stdin.readline()
        {code}
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    return proc


def stages(parent):
    return sorted(p.name for p in parent.iterdir() if p.name.endswith(".stage"))


# --- staging folders -------------------------------------------------------------------------


def test_a_staging_folder_left_by_a_killed_command_is_removed(tmp_path):
    out = tmp_path / "o"
    proc = holder("", out)
    [stage] = stages(tmp_path)
    assert is_stage_name(stage, "o")
    assert json.loads((tmp_path / stage / MARKER).read_text())["target"] == str(out)
    proc.kill()  # as a SIGKILL between staging and the swap leaves it
    proc.wait()
    ran(cli("run", "--n-cpi", "60", "--out", out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_only_this_folders_stale_stages_are_removed(tmp_path):
    s1 = tmp_path / "S1"
    mine = {  # a user's folders: no crnsim marker, or one for another folder
        ".S1.mybackup.stage": None,
        f"{stage_prefix('S1')}abcdefgh.stage": None,
        f"{stage_prefix('S1')}zzzzzzzz.stage": {"written_by": "crnsim", "role": "new",
                                                "target": str(tmp_path / "S2")},
        ".a.b.stage": None,
    }  # fmt: skip
    for name, marker in mine.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "thesis.tex").write_text("mine")
        if marker:
            (tmp_path / name / MARKER).write_text(json.dumps(marker))
    live = holder("print('committed', flush=True)", tmp_path / "S1.x")  # --out S1.x, live
    try:
        for out in (s1, tmp_path / "*", tmp_path / "S1.x.crnsim-"):
            ran(cli("run", "--n-cpi", "60", "--out", out))
        live.stdin.write("\n")
        live.stdin.flush()
        assert live.stdout.readline().strip() == "committed"  # its stage was not touched
    finally:
        live.kill()
        live.wait()
    assert (tmp_path / "S1.x" / "periods.parquet").read_bytes() == b"half"
    for name in mine:
        assert (tmp_path / name / "thesis.tex").read_text() == "mine", name
    assert stages(tmp_path) == sorted(mine)


def test_stage_names_are_exact_not_globs():
    assert is_stage_name(".R.crnsim-ab_d1234.stage", "R")
    assert not is_stage_name(".R.x.crnsim-abcd1234.stage", "R")  # --out R.x
    assert not is_stage_name(".R.crnsim-abcd1234.stage", "R.x")
    assert not is_stage_name(".a.crnsim-abcd1234.stage", "*")
    assert not is_stage_name(".a.b.stage", "*") and not is_stage_name(".R.mybackup.stage", "R")
    assert is_stage_name(f"{stage_prefix('x' * 250)}abcd1234.stage", "x" * 250)


# --- manifests -------------------------------------------------------------------------------

BAD_FILES = [["../f"], [None], [["f"]], [3], ["a/b"], [""], ["."], [".."], ["a\0b"], ["x", "x"],
             [".store"], [".lock"], "f", {"f": 1}, None]  # fmt: skip


@pytest.mark.parametrize("files", BAD_FILES, ids=repr)
def test_a_manifest_whose_entries_are_not_plain_names_is_damaged(files, tmp_path):
    out = tmp_path / "o"
    ran(cli("run", "--n-cpi", "60", "--out", out))
    (tmp_path / "f").write_text("mine")
    doc = json.loads((out / ".crnsim.json").read_text())
    (out / ".crnsim.json").write_text(json.dumps({**doc, "files": files}))
    for extra in ((), ("--force",)):
        refused(cli("run", "--n-cpi", "60", "--out", out, *extra), "damaged manifest")
    assert (tmp_path / "f").read_text() == "mine"


def test_a_manifest_naming_a_file_elsewhere_deletes_nothing(tmp_path):
    out = tmp_path / "o"
    ran(cli("run", "--n-cpi", "60", "--out", out))
    victim = tmp_path / "thesis.tex"
    victim.write_text("mine")
    doc = json.loads((out / ".crnsim.json").read_text())
    for name in (str(victim), "../thesis.tex"):
        (out / ".crnsim.json").write_text(json.dumps({**doc, "files": [*doc["files"], name]}))
        refused(cli("run", "--n-cpi", "60", "--out", out, "--force"), "damaged manifest")
    assert victim.read_text() == "mine"


def test_a_listed_file_that_is_not_the_one_crnsim_wrote_is_kept(tmp_path):
    out = tmp_path / "o"
    ran(cli("run", "--n-cpi", "60", "--out", out))
    doc = json.loads((out / ".crnsim.json").read_text())
    assert set(doc["written"]) == set(doc["files"]) and "periods.parquet" in doc["files"]
    (out / "thesis.tex").write_text("mine")  # listed by a folder received from someone else
    (out / ".crnsim.json").write_text(json.dumps({**doc, "files": [*doc["files"], "thesis.tex"]}))
    refused(cli("run", "--n-cpi", "60", "--out", out, "--force"), "'thesis.tex'", "not the file")
    assert (out / "thesis.tex").read_text() == "mine"
    (out / ".crnsim.json").write_text(json.dumps(doc))
    (out / "thesis.tex").unlink()
    (out / "periods.parquet").write_text("my edit")  # a listed file, replaced by the user
    refused(cli("run", "--n-cpi", "60", "--out", out, "--force"), "'periods.parquet'")
    assert (out / "periods.parquet").read_text() == "my edit"


def test_a_copied_results_folder_still_verifies(tmp_path):
    out, copy = tmp_path / "o", tmp_path / "c"
    ran(cli("run", "--n-cpi", "60", "--out", out))
    shutil.copytree(out, copy)  # other inodes and times: the contents verify (SHA-256)
    ran(cli("run", "--n-cpi", "60", "--out", copy, "--force"))


def test_a_changed_file_is_kept_even_if_it_changes_after_the_check(tmp_path):
    (tmp_path / "a").write_text("crnsim's")
    from crnsim.ownership import fingerprint

    manifest = {"files": ["a", "b"], "written": {"a": fingerprint(tmp_path / "a")}}
    (tmp_path / "b").write_text("no fingerprint: never verified")
    assert unchanged(tmp_path / "a", manifest["written"]["a"])
    (tmp_path / "a").write_text("user's!")  # same size, another mtime and contents
    assert remove_listed(tmp_path, manifest) == ["a", "b"]
    assert (tmp_path / "a").read_text() == "user's!"


# --- the task store --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One finished sweep for the tests below (each gets a copy); its figures play no part
    in them."""
    where = tmp_path_factory.mktemp("swept")
    sweep = where / "s.toml"
    sweep.write_text(SWEEP)
    ran(cli("sweep", sweep, "--out", where / "o", "--workers", "1", "--no-figures"))
    return where


@pytest.fixture
def sweep_folder(swept, tmp_path):
    """A sweep file and its finished folder, in this test's own folder."""
    shutil.copy(swept / "s.toml", tmp_path / "s.toml")
    shutil.copytree(swept / "o", tmp_path / "o", symlinks=True)
    return tmp_path / "s.toml", tmp_path / "o"


def test_a_users_file_in_the_store_survives_run_force(sweep_folder):
    sweep, out = sweep_folder
    (out / ".store" / "mine.txt").write_text("mine")
    for args in (("run", "--n-cpi", "60"), ("sweep", sweep, "--workers", "1")):
        refused(cli(*args, "--out", out, "--force"), ".store/mine.txt")
    refused(cli("sweep", sweep, "--out", out, "--resume"), ".store/mine.txt")
    assert (out / ".store" / "mine.txt").read_text() == "mine"
    (out / ".store" / "mine.txt").unlink()
    ran(cli("run", "--n-cpi", "60", "--out", out, "--force"))
    assert not (out / ".store").exists()


def test_the_store_is_cleared_file_by_file(tmp_path):
    store = tmp_path / ".store"
    store.mkdir()
    for name in ("grid.json", "g000-r000000.parquet", ".g000-r000001.parquet.x.tmp", "mine"):
        (store / name).write_text("x")
    assert clear_store(store) == [".store/mine"]
    assert sorted(os.listdir(store)) == ["mine"]


def test_a_store_that_is_a_symlink_is_never_followed(sweep_folder, tmp_path):
    sweep, out = sweep_folder
    user = tmp_path / "user"
    shutil.move(out / ".store", user)  # files named as crnsim's, in the user's folder
    (out / ".store").symlink_to(user)
    for args in (("run", "--n-cpi", "60", "--force"), ("sweep", sweep, "--force"),
                 ("sweep", sweep, "--resume")):  # fmt: skip
        refused(cli(*args, "--out", out), "symbolic link")
    assert "grid.json" in os.listdir(user)
    assert clear_store(out / ".store") == [] and not os.path.lexists(out / ".store")
    assert "grid.json" in os.listdir(user)  # the link went, not what it points to


def test_a_task_path_that_is_a_folder_is_one_line(sweep_folder):
    sweep, out = sweep_folder
    task = next((out / ".store").glob("g*.parquet"))
    task.unlink()
    task.mkdir()
    (task / "x").write_text("mine")
    for extra in ("--resume", "--force"):
        refused(cli("sweep", sweep, "--out", out, extra), task.name, "not a task file")
    assert (task / "x").read_text() == "mine"


# --- locks, mounts, errors -------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind",
    # the fifo is the one that could hang; the others, a crnsim process each, are slow
    [
        "fifo",
        pytest.param("symlink", marks=pytest.mark.slow),
        pytest.param("folder", marks=pytest.mark.slow),
    ],
)
def test_a_lock_that_is_not_a_regular_file_is_refused_at_once(kind, tmp_path):
    out = tmp_path / "o"
    ran(cli("run", "--n-cpi", "60", "--out", out))
    (out / ".lock").unlink()
    target = tmp_path / "mine"
    target.write_text("mine")
    {"fifo": lambda p: os.mkfifo(p), "symlink": lambda p: p.symlink_to(target),
     "folder": lambda p: p.mkdir()}[kind](out / ".lock")  # fmt: skip
    cmd = [sys.executable, "-m", "crnsim", "run", "--n-cpi", "60", "--out", str(out), "--force"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)  # never a hang
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert ".lock is not a regular file" in res.stderr
    with pytest.raises(ConfigError, match="not a regular file"), results_folder(out, force=True):
        pass
    assert target.read_text() == "mine"


@pytest.mark.parametrize("how", ["mount point", "cross-device link"])
def test_an_out_on_another_file_system_stages_inside_it(how, tmp_path, monkeypatch):
    out = tmp_path / "o"
    if how == "mount point":
        monkeypatch.setattr("crnsim.io.mount_point", lambda real: True)
    else:
        real_link = os.link

        def link(src, dst, *a, **kw):
            if str(dst).endswith(".stage/.lock"):
                raise OSError(errno.EXDEV, os.strerror(errno.EXDEV))
            return real_link(src, dst, *a, **kw)

        monkeypatch.setattr(os, "link", link)
    ran(cli("run", "--n-cpi", "60", "--seed", "1", "--out", out, "--trace"))
    ran(cli("run", "--n-cpi", "60", "--seed", "2", "--out", out, "--force"))
    assert json.loads((out / "scenario.json").read_text())["seed"] == 2
    assert not (out / "truth.parquet").exists()  # the old traced files went
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    doc = json.loads((out / ".crnsim.json").read_text())
    assert sorted(os.listdir(out)) == sorted([*doc["files"], ".crnsim.json", ".lock"])


def _can_mount(path):
    cmd = ["unshare", "-m", "sh", "-c", f"mount -t tmpfs none {path}"]
    try:
        return subprocess.run(cmd, capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


@pytest.mark.slow  # a mount namespace and two crnsim processes
def test_an_out_that_is_a_real_mount_point_works(tmp_path):
    out = tmp_path / "m"
    out.mkdir()
    if not _can_mount(out):
        pytest.skip("no private mount namespace here (needs root and unshare)")
    run = f"{sys.executable} -m crnsim run --n-cpi 60 --out {out}"
    script = f"mount -t tmpfs none {out} && {run} && {run} --seed 2 --force && ls -A {out}"
    res = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "cross-device" not in res.stderr and ".crnsim.json" in res.stdout
    assert ".stage" not in res.stdout


def test_a_permission_changed_in_the_commit_does_not_mask_the_error(tmp_path, monkeypatch):
    def full(a, b):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr("crnsim.io.exchange", full)
    monkeypatch.setattr("pathlib.Path.unlink", denied)
    monkeypatch.setattr(os, "rmdir", denied)
    refused(cli("run", "--n-cpi", "60", "--out", tmp_path / "o"), "no space left")


def test_check_output_never_raises_but_one_line(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / ".crnsim.json").write_text('{"files": [[1], 2]}')
    with pytest.raises(ConfigError, match="damaged manifest"):
        check_output(out, force=True)
    (out / ".crnsim.json").write_text('{"files": [], "written": {"x": 1}}')
    with pytest.raises(ConfigError, match="damaged manifest"):
        check_output(out, force=True)


def test_a_second_ctrl_c_does_not_cut_the_cleanup_short(tmp_path, monkeypatch):
    """Ctrl-C twice: the second lands while a failed command removes its new folder. The
    cleanup finishes (nothing left, not even .lock), then the interrupt goes on."""
    import signal

    import crnsim.io as crn_io

    holds_nothing = crn_io._holds_nothing

    def interrupted_again(path):
        os.kill(os.getpid(), signal.SIGINT)  # held back until the cleanup is done
        return holds_nothing(path)

    monkeypatch.setattr(crn_io, "_holds_nothing", interrupted_again)
    out = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt), crn_io.results_folder(out, keep_store=False):
        raise KeyboardInterrupt  # the first Ctrl-C, mid-run
    assert not out.exists()
