"""The layers: the library never imports the paper's reproduction, nor the command line."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import crnsim

PACKAGE = Path(crnsim.__file__).parent
#: Modules above the library: they may import anything.
TOP = {"cli.py", "__main__.py"}


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at any depth (deferred imports in functions too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def library_files() -> list[Path]:
    return [
        p
        for p in PACKAGE.rglob("*.py")
        if p.relative_to(PACKAGE).parts[0] != "paper" and p.name not in TOP
    ]


def test_library_never_imports_the_paper_or_the_cli():
    files = library_files()
    assert len(files) > 10
    bad = {
        str(p.relative_to(PACKAGE)): sorted(
            m for m in imported_modules(p) if m.startswith(("crnsim.paper", "crnsim.cli"))
        )
        for p in files
    }
    assert not {k: v for k, v in bad.items() if v}


def test_importing_the_library_loads_no_paper_module():
    code = (
        "import sys, crnsim, crnsim.experiments, crnsim.experiments.sweep, crnsim.tables; "
        "import crnsim.plots, crnsim.console, crnsim.animation; "
        "assert not [m for m in sys.modules if m.startswith('crnsim.paper')], 'paper imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_paper_modules_stay_small():
    sizes = {p.name: len(p.read_text().splitlines()) for p in (PACKAGE / "paper").glob("*.py")}
    assert sizes and max(sizes.values()) <= 500, sizes
