"""Provenance: one version in one place, and every result records the code that made it."""

import json
import subprocess
import tomllib
from pathlib import Path

import pandas as pd
from typer.testing import CliRunner

import crnsim
from crnsim import provenance
from crnsim.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def test_one_version_in_one_place():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert crnsim.__version__ == declared  # read from the installed metadata, not repeated
    hits = [
        p
        for p in (ROOT / "src" / "crnsim").rglob("*.py")
        if declared in p.read_text(encoding="utf-8")
    ]
    assert hits == [], f"the version is written out again in {hits}"
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    release = declared.split(".dev")[0]  # a .devN version writes into its release's section
    assert f"\n## {release} " in changelog or f"\n## {release}\n" in changelog


def test_code_provenance_names_the_checkout():
    got = provenance.code_provenance()
    assert got["version"] == crnsim.__version__
    assert len(got["source_digest"]) >= 12
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    if head:  # tests run from a git checkout
        assert got["commit"] == head and isinstance(got["dirty"], bool)


def test_outside_a_checkout_there_is_no_commit(monkeypatch):
    monkeypatch.setattr(provenance, "_git", lambda folder, *args: None)
    provenance.git_state.cache_clear()
    try:
        got = provenance.code_provenance()
    finally:
        provenance.git_state.cache_clear()
    assert "commit" not in got and "dirty" not in got
    assert {"version", "source_digest"} <= set(got)


def test_git_failure_is_none(tmp_path):
    assert provenance._git(tmp_path / "missing", "rev-parse", "HEAD") is None


def test_a_run_folder_records_the_code(tmp_path):
    out = tmp_path / "o"
    res = runner.invoke(app, ["run", "--n-cpi", "40", "--out", str(out)])
    assert res.exit_code == 0, res.output
    code = json.loads((out / "scenario.json").read_text())["code"]
    assert code == json.loads(json.dumps(provenance.code_provenance()))


def test_a_sweep_records_the_code(tmp_path):
    s = tmp_path / "s.toml"
    s.write_text('runs = 1\npolicies = ["random"]\n[scenario]\nn_cpi = 40\n[grid]\ncapacity = [2]')
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(s), "--out", str(out), "--workers", "1", "--no-figures"])
    assert res.exit_code == 0, res.output
    want = json.loads(json.dumps(provenance.code_provenance()))
    about = json.loads((out / "provenance.json").read_text())
    assert {k: about[k] for k in want} == want and about["runs"] == 1
    assert pd.read_parquet(out / "runs.parquet").attrs["crnsim"] == want
