"""The compiled-code cache is keyed file by file, by the code each file's steps can call:
an edit of a step re-keys every step that calls it, directly or through others, and an edit
of code no step calls (the figures, the command line, a docstring of the experiments)
re-keys nothing, so it compiles nothing and leaves the cache warm."""

from __future__ import annotations

import importlib
import json
import shutil
import sys
import types
from pathlib import Path

import pytest

import crnsim.engine.jit as jit
import crnsim.warmup as warmup
from crnsim.engine import cache_keys as ck

#: Compiled files that never reach the filter, and some that do, through others.
NOT_FILTER = {"assignment.py", "gospa.py", "fusion/base.py"}
FILTER_CALLERS = {"node_kernel.py", "fusion_center.py", "engine/periods.py", "policies/aoi.py"}


@pytest.fixture
def copy(tmp_path: Path) -> Path:
    """A copy of the package's source, to edit."""
    dst = tmp_path / "src" / "crnsim"
    shutil.copytree(ck.PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__", "*.nb?"))
    return dst


def keys(package: Path) -> dict[str, str]:
    return {
        p.relative_to(package).as_posix(): ck.module_key(p, package)
        for p in ck.compiled_files(package)
    }


def edit(path: Path, text: str = "\n# an edit\n") -> None:
    with path.open("a", encoding="utf-8") as f:
        f.write(text)


def test_the_compiled_files_are_found():
    names = set(keys(ck.PACKAGE))
    assert NOT_FILTER | FILTER_CALLERS | {"kalman.py", "engine/loop.py"} <= names
    assert "engine/jit.py" not in names and "plots.py" not in names and "cli.py" not in names


def test_an_edit_of_a_step_rekeys_its_callers_and_no_other(copy):
    before = keys(copy)
    edit(copy / "kalman.py")
    after = keys(copy)
    changed = {name for name in before if before[name] != after[name]}
    assert {"kalman.py"} | FILTER_CALLERS <= changed
    assert not changed & NOT_FILTER
    # exactly the files whose steps can reach the filter
    reach = {n for n in before if copy / "kalman.py" in ck.dependencies(copy / n, copy)}
    assert changed == reach


def test_an_edit_reaches_callers_through_other_files(copy):
    # policies/ucb.py imports none of these itself: the engine's loop, the FC's steps and
    # the fusion rules stand between it and fusion/base.py.
    assert copy / "fusion" / "base.py" not in ck.imported_files(copy / "policies" / "ucb.py", copy)
    before = keys(copy)
    edit(copy / "fusion" / "base.py")
    after = keys(copy)
    assert before["policies/ucb.py"] != after["policies/ucb.py"]
    assert before["kalman.py"] == after["kalman.py"]


def test_an_edit_of_the_decorator_rekeys_every_step(copy):
    before = keys(copy)
    edit(copy / "engine" / "jit.py")
    after = keys(copy)
    assert all(before[n] != after[n] for n in before)


@pytest.mark.parametrize(
    "path",
    ["plots.py", "cli.py", "animation.py", "experiments/sweep.py", "paper/report.py"],
)
def test_an_edit_of_code_no_step_calls_rekeys_nothing(copy, path):
    before, digest = keys(copy), ck.kernels_digest(copy)
    target = copy / path
    text = target.read_text(encoding="utf-8")
    # a docstring's edit, where there is one; else a comment
    if text.startswith('"""'):
        target.write_text('"""Edited. ' + text[3:], encoding="utf-8")
    else:
        edit(target)
    assert keys(copy) == before and ck.kernels_digest(copy) == digest


def test_the_warm_stamp_follows_the_keys(copy, tmp_path, monkeypatch):
    monkeypatch.setattr(ck, "PACKAGE", copy)
    monkeypatch.setattr(jit, "cache_dir", lambda: str(tmp_path / "cache"))
    monkeypatch.setattr(jit, "COMPILED", True)
    monkeypatch.setattr(warmup, "run_job", lambda name: name)  # no real compilation
    warmup.warm_up(1)
    assert warmup.is_warm()
    edit(copy / "plots.py")
    assert warmup.is_warm()  # nothing to compile: still warm
    edit(copy / "kalman.py")
    assert not warmup.is_warm()  # the filter and its callers compile again


def _file_of(value: object) -> Path | None:
    """The source file ``value`` comes from (module, compiled function, function, class)."""
    if isinstance(value, types.ModuleType):
        name = getattr(value, "__file__", None)
    elif hasattr(value, "py_func"):
        name = value.py_func.__code__.co_filename
    elif isinstance(value, types.FunctionType):
        name = value.__code__.co_filename
    elif isinstance(value, type):
        name = getattr(sys.modules.get(value.__module__), "__file__", None)
    else:
        return None
    return Path(name).resolve() if name else None


def _names(code: types.CodeType) -> set[str]:
    found = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            found |= _names(const)
    return found


def test_every_name_a_compiled_step_uses_is_in_its_key():
    """The real package: each module, compiled function, function or class a compiled
    function names (a global, an attribute of a module it names, a closed-over value)
    comes from a file its key covers."""
    from numba.core.dispatcher import Dispatcher

    missing: dict[str, set[str]] = {}
    checked = 0
    for path in ck.compiled_files():
        dotted = ".".join(path.relative_to(ck.PACKAGE.parent).with_suffix("").parts)
        module = importlib.import_module(dotted.removesuffix(".__init__"))
        covered = ck.dependencies(path)
        for fn in vars(module).values():
            if not isinstance(fn, Dispatcher) or Path(fn.py_func.__code__.co_filename) != path:
                continue
            checked += 1
            names = _names(fn.py_func.__code__)
            used = [fn.py_func.__globals__[n] for n in names if n in fn.py_func.__globals__]
            used += [c.cell_contents for c in fn.py_func.__closure__ or ()]
            used += [
                getattr(m, n)
                for m in list(used)
                if isinstance(m, types.ModuleType)
                for n in names
                if hasattr(m, n)
            ]
            for value in used:
                where = _file_of(value)
                if where is not None and ck.PACKAGE in where.parents and where not in covered:
                    missing.setdefault(f"{dotted}.{fn.__name__}", set()).add(str(where))
    assert checked > 50
    assert not missing


def make_package(root: Path, files: dict[str, str]) -> Path:
    package = root / "crnsim"
    for name, text in files.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(text, encoding="utf-8")
    for folder in [package, *(p for p in package.rglob("*") if p.is_dir())]:
        (folder / "__init__.py").touch()
    return package


def test_which_imports_count(tmp_path):
    pkg = make_package(
        tmp_path,
        {
            "a.py": (
                "from typing import TYPE_CHECKING\n"
                "import numpy as np\n"
                "from crnsim.b import f\n"
                "if TYPE_CHECKING:\n    from crnsim import e\n"
                "try:\n    import crnsim.sub.x as X\nexcept ImportError:\n    X = None\n"
                "def deferred():\n    from crnsim.c import h\n    return h\n"
                "def factory():\n    from crnsim.d import k\n"
                "    def made():\n        return k\n    return made\n"
            ),
            "b.py": "import crnsim.sub.y\n",
            "c.py": "",
            "d.py": "",
            "e.py": "",
            "sub/x.py": "from . import y\nfrom .. import c\nfrom .y import z\n",
            "sub/y.py": "z = 1\n",
        },
    )
    direct = ck.imported_files(pkg / "a.py", pkg)
    assert direct == {pkg / "b.py", pkg / "e.py", pkg / "sub" / "x.py", pkg / "d.py"}
    assert ck.imported_files(pkg / "sub" / "x.py", pkg) == {pkg / "sub" / "y.py", pkg / "c.py"}
    # `import crnsim.sub.y` binds crnsim: the packages on the way count
    assert ck.imported_files(pkg / "b.py", pkg) == {
        pkg / "__init__.py",
        pkg / "sub" / "__init__.py",
        pkg / "sub" / "y.py",
    }
    assert pkg / "c.py" in ck.dependencies(pkg / "a.py", pkg)  # through sub/x.py
    before = ck.module_key(pkg / "a.py", pkg)
    edit(pkg / "sub" / "y.py")
    assert ck.module_key(pkg / "a.py", pkg) != before
    still = ck.module_key(pkg / "c.py", pkg)
    edit(pkg / "e.py")
    assert ck.module_key(pkg / "c.py", pkg) == still


def test_a_step_is_cached_in_its_files_folder():
    import crnsim.kalman as kalman

    path = Path(kalman.__file__).resolve()
    want = Path(jit.cache_dir()) / ck.folder_name(path)
    assert want.name.startswith("crnsim.kalman-")
    assert Path(kalman.keep_definite._cache.cache_path).parent == want


def test_a_users_step_is_keyed_by_its_file_and_the_crnsim_code_it_imports(tmp_path):
    user = tmp_path / "mykernels.py"
    user.write_text(
        "from crnsim.engine.jit import njit\nfrom crnsim.kalman import predict\n"
        "@njit\ndef twice(x):\n    return 2 * x\n",
        encoding="utf-8",
    )
    deps = ck.dependencies(user)
    assert {user, ck.PACKAGE / "engine" / "jit.py", ck.PACKAGE / "kalman.py"} <= deps
    spec = importlib.util.spec_from_file_location("mykernels", user)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    folder = Path(module.twice._cache.cache_path).parent
    assert folder == Path(jit.cache_dir()) / f"mykernels-{ck.module_key(user)}"


@pytest.fixture
def index(tmp_path, monkeypatch) -> Path:
    """An index of imports of its own (the process's is left as it was)."""
    for name, value in (("_index", None), ("_index_file", None), ("_changed", set())):
        monkeypatch.setattr(ck, name, value)
    return tmp_path / "imports.json"


def new_process(index: Path) -> None:
    """What a new process knows: the index on disk, nothing in memory."""
    ck._read_names.cache_clear()
    ck._resolved.cache_clear()
    ck._index, ck._index_file = None, None
    ck.use_index(index)


def test_the_index_of_imports_never_hides_an_edit(copy, index):
    gospa = copy / "gospa.py"
    ck.use_index(index)
    assert copy / "kalman.py" not in ck.dependencies(gospa, copy)
    ck.save_index()
    assert str(gospa) in json.loads(index.read_text())
    new_process(index)
    assert ck.imported_files(gospa, copy) == {copy / "assignment.py", copy / "engine" / "jit.py"}
    assert ck._read_names.cache_info().misses == 0  # read from the index, not parsed
    edit(gospa, "\nfrom crnsim.kalman import keep_definite  # noqa\n")
    new_process(index)
    assert copy / "kalman.py" in ck.dependencies(gospa, copy)
    index.write_text("{not json", encoding="utf-8")
    new_process(index)
    assert copy / "kalman.py" in ck.dependencies(gospa, copy)
