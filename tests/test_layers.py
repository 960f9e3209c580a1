"""The layers: the library never imports the paper's reproduction, nor the command line; the
metrics never import the policies; and no module imports itself back through others."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import crnsim

PACKAGE = Path(crnsim.__file__).parent
#: Modules above the library: they may import anything.
TOP = {"cli.py", "cli_common.py", "cli_tools.py", "__main__.py"}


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


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def load_time_imports(path: Path, modules: set[str]) -> set[str]:
    """The crnsim modules a file imports when it is loaded: its module-level imports (not the
    deferred ones in functions, nor those under ``if TYPE_CHECKING``), each with the packages
    it loads on the way (``crnsim.a.b`` loads ``crnsim.a``) other than the file's own."""
    own = module_name(path).split(".")
    found: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                    visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
            else:
                add_import(node, modules, found)

    visit(ast.parse(path.read_text(encoding="utf-8")).body)
    return with_packages(found, own, modules)


def add_import(node: ast.stmt, modules: set[str], found: set[str]) -> None:
    """The modules an import statement names (absolute imports only) into ``found``."""
    if isinstance(node, ast.Import):
        found.update(a.name for a in node.names)
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        for a in node.names:
            sub = f"{node.module}.{a.name}"
            found.add(sub if sub in modules else node.module)


def with_packages(found: set[str], own: list[str], modules: set[str]) -> set[str]:
    """The crnsim modules of ``found``, each with the packages it loads on the way, other
    than those of the importing module ``own`` (its name's parts)."""
    loaded: set[str] = set()
    for name in found & modules:
        parts = name.split(".")
        loaded |= {
            ".".join(parts[:i])
            for i in range(1, len(parts) + 1)
            if parts[:i] != own[:i] or i > len(own)
        }
    return loaded & modules


def all_imports(path: Path, modules: set[str]) -> set[str]:
    """The crnsim modules a file imports anywhere (deferred imports in functions too), each
    with the packages it loads on the way, other than the file's own."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.stmt):
            add_import(node, modules, found)
    return with_packages(found, module_name(path).split("."), modules)


def cycles_of(graph: dict[str, set[str]]) -> list[list[str]]:
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def walk(m: str) -> None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append([*path[path.index(n) :], n])
            elif n not in state:
                walk(n)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            walk(m)
    return cycles


def test_no_import_cycles():
    paths = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {m: load_time_imports(p, set(paths)) for m, p in paths.items()}
    assert graph["crnsim.policies.aoi"] >= {"crnsim.policies.solvers", "crnsim.engine.jit"}
    cycles = cycles_of(graph)
    assert not cycles, [" -> ".join(c) for c in cycles]


#: Deferred imports that still close a cycle: crnsim.nodes' shim for the names that moved
#: to crnsim.node_history (it goes with the moved names, after their deprecation release).
KNOWN_DEFERRED = {("crnsim.nodes", "crnsim.node_history")}


def test_no_import_cycles_even_through_imports_inside_functions():
    paths = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {m: all_imports(p, set(paths)) for m, p in paths.items()}
    assert "crnsim.policies.compiled" in graph["crnsim.policies.base"]  # deferred ones count
    for a, b in KNOWN_DEFERRED:
        graph[a].discard(b)
    cycles = cycles_of(graph)
    assert not cycles, [" -> ".join(c) for c in cycles]


def test_the_metrics_never_import_the_policies():
    for name in ("metrics.py", "gospa.py", "assignment.py"):
        imports = imported_modules(PACKAGE / name)
        assert not [m for m in imports if m.startswith("crnsim.policies")], name


#: "No module over about 500 lines" (issue 8): a module that grows past this is split.
MAX_MODULE_LINES = 520


def test_no_module_is_over_about_500_lines():
    lines = {
        str(p.relative_to(PACKAGE)): len(p.read_text(encoding="utf-8").splitlines())
        for p in PACKAGE.rglob("*.py")
    }
    long = {name: n for name, n in lines.items() if n > MAX_MODULE_LINES}
    assert not long, f"split these modules: {long}"
