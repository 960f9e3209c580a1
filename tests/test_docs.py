"""Every Python example in README.md and docs/*.md runs, as written.

A block is skipped only when marked just above it: ``<!-- illustrative: why -->`` (it
needs what CI has not, such as a Slurm cluster), or ``<!-- needs: registry -->`` (it uses
the policy registry, ``crnsim.policies.register``; it runs as soon as that exists). The
blocks of one file run in order in one namespace, in a temporary directory, as a reader
would paste them.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import crnsim.policies

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(?:<!--\s*(?P<mark>[^>]*?)\s*-->\s*\n)?```python\n(?P<code>.*?)```", re.S)
HAS_REGISTRY = hasattr(crnsim.policies, "register")


def blocks(path: Path) -> list[tuple[str, str]]:
    """(mark, code) of every ```python block of a file, in order."""
    return [(m.group("mark") or "", m.group("code")) for m in BLOCK.finditer(path.read_text())]


def test_the_docs_have_examples():
    counted = {p.name: len(blocks(p)) for p in FILES}
    assert counted["README.md"] >= 1 and sum(counted.values()) >= 10, counted


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in FILES if blocks(p)], ids=lambda p: p.name)
def test_examples_run(path: Path, tmp_path: Path):
    # One fresh interpreter per file: a registry entry or a global of one page cannot
    # leak into another.
    import subprocess
    import sys

    parts, skipped = [], []
    for i, (mark, code) in enumerate(blocks(path)):
        if mark.startswith("illustrative"):
            continue
        assert mark in ("", "needs: registry"), f"{path.name}: unknown mark {mark!r}"
        if mark == "needs: registry" and not HAS_REGISTRY:
            skipped.append(f"block {i + 1}")
            continue
        parts.append(f"# --- {path.name}, block {i + 1}\n{code}")
    script = tmp_path / "examples.py"
    script.write_text("\n".join(parts))
    res = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    import re as _re

    missing = _re.search(r"ModuleNotFoundError: No module named '([\w.]+)'", res.stderr)
    if res.returncode and missing and not missing.group(1).startswith("crnsim"):
        pytest.skip(f"{path.name} needs {missing.group(1)!r}, an optional extra not installed")
    assert res.returncode == 0, f"{path.name}: an example fails as written:\n{res.stderr[-3000:]}"
    if skipped:
        pytest.skip(f"ran the rest; {', '.join(skipped)} need crnsim.policies.register (not yet)")


@pytest.mark.slow
def test_docs_site_builds_without_a_warning(tmp_path: Path):
    import subprocess
    import sys

    pytest.importorskip("mkdocs", reason="the docs extra is not installed: pip install '.[docs]'")
    pytest.importorskip("mkdocstrings", reason="the docs extra is not installed")
    res = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").is_file()
    # No Sphinx role is left raw on any page (tools/sphinx_roles.py converts them).
    raw = re.compile(r":(?:func|meth|class|mod|data|attr|exc|obj):(?:<code>|`)")
    for page in (tmp_path / "site").rglob("*.html"):
        hits = raw.findall(page.read_text())
        assert not hits, f"{page.relative_to(tmp_path)}: raw Sphinx roles {hits[:3]}"
