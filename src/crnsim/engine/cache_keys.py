"""What keys the compiled-code cache: for each file of compiled steps, a hash of the code
they can call.

numba checks a cached function against its own file only, not against the compiled
functions it calls in other files (whose machine code it has copied in, inlined or
linked), so a kernel compiled against an older step of another file would be reused,
silently. The key of a file is therefore a hash of its source and of the source of every
crnsim module it imports, transitively: the code its compiled functions can reach. An edit
to a file re-keys the files that import it, directly or not, and no others: editing
``crnsim/kalman.py`` recompiles the filter and every step built on it; editing
``crnsim/plots.py``, which no compiled step imports, recompiles nothing.

Which imports count: those a module runs when it is loaded (at the top, or under an
``if``, ``try`` or ``class`` there), because they fill the module's namespace, which is
where numba looks up the names a compiled function uses; and those inside a function that
makes functions (one it makes may close over what it imported). An import inside any other
function binds that function's local names, which no compiled function can see.
``from P import name`` counts the module ``P.name`` if there is one, else ``P``;
``import P.Q`` counts ``P.Q`` and, unless it is renamed (``as``), the packages on the way
(the name it binds is ``P``). Python also runs the ``__init__`` of each package on the way
of a ``from`` import, but the importing module reads nothing of it, so it does not count.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
from functools import cache
from pathlib import Path

#: The package whose modules are followed (a test may point it at a copy).
PACKAGE = Path(__file__).resolve().parent.parent

#: Changes when the way keys are made changes, so that old keys are never reused.
SCHEME = b"crnsim-kernel-key-1"

Stamp = tuple[int, int]


def _package(package: Path | None) -> Path:
    return PACKAGE if package is None else package


def module_file(dotted: str, package: Path | None = None) -> Path | None:
    """The file of module ``dotted`` inside ``package`` (its ``__init__.py`` for a package),
    or None for a module of another package or no module at all."""
    package = _package(package)
    parts = dotted.split(".")
    if parts[0] != package.name:
        return None
    base = package.joinpath(*parts[1:])
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _own_package(path: Path, package: Path) -> list[str] | None:
    """The dotted parts of the package ``path`` belongs to (None outside ``package``)."""
    try:
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
    except ValueError:
        return None
    return parts[:-1]  # a module's package; for an __init__.py, the package itself


def _counted_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module that count (see the module doc)."""
    found: list[ast.Import | ast.ImportFrom] = []
    functions = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                found.append(child)
            elif isinstance(child, functions):
                inner = list(ast.walk(child))[1:]
                if any(isinstance(n, functions) for n in inner):  # a factory
                    found.extend(n for n in inner if isinstance(n, (ast.Import, ast.ImportFrom)))
            else:
                visit(child)

    visit(tree)
    return found


def _stamp(path: Path) -> Stamp:
    """When and how big: what says a file may have changed (as numba's own stamp does)."""
    st = path.stat()
    return st.st_mtime_ns, st.st_size


def imported_files(path: Path, package: Path | None = None) -> frozenset[Path]:
    """The files of ``package`` that ``path``'s counted imports name, directly."""
    return _resolved(path, _stamp(path), _package(package))


@cache
def _resolved(path: Path, stamp: Stamp, package: Path) -> frozenset[Path]:
    # once per version of the file and process (a file added since is not seen)
    found = (
        module_file(first, package) or (module_file(second, package) if second else None)
        for first, second in imported_names(path, package)
    )
    return frozenset(p for p in found if p is not None and p != path)


def imported_names(path: Path, package: Path | None = None) -> tuple[tuple[str, str], ...]:
    """The modules ``path``'s counted imports name, each as (module, fallback): ``from P
    import name`` is ("P.name", "P"), the module if there is one, else P; ``import P.Q`` is
    ("P", ""), ("P.Q", "") (only the last when renamed). Read from the file once per
    version of it (and kept in :data:`index` between processes, when that is set)."""
    package = _package(package)
    key, stamp = str(path), list(_stamp(path))
    own = _own_package(path, package)
    if _index is not None:
        entry = _index.get(key)
        if entry is not None and entry[0] == stamp and entry[1] == own:
            return tuple((a, b) for a, b in entry[2])
    names = _read_names(path, tuple(stamp), tuple(own) if own is not None else None)
    if _index is not None:
        _index[key] = [stamp, own, [list(n) for n in names]]
        _changed.add(key)
    return names


@cache
def _read_names(
    path: Path, stamp: tuple[int, ...], own: tuple[str, ...] | None
) -> tuple[tuple[str, str], ...]:
    tree = ast.parse(path.read_bytes(), filename=str(path))
    names: list[tuple[str, str]] = []
    for node in _counted_imports(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                # `import P.Q` binds P, from which P.Q's siblings are reachable too
                named = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
                names.extend((name, "") for name in named[-1 if alias.asname else 0 :])
            continue
        if node.level:  # relative: only inside the package
            if own is None or node.level - 1 > len(own):
                continue
            base = [*own[: len(own) - (node.level - 1)], *([node.module] if node.module else [])]
            source = ".".join(base)
        else:
            source = node.module or ""
        names.extend((f"{source}.{alias.name}", source) for alias in node.names)
    return tuple(dict.fromkeys(names))


#: What :func:`imported_names` read, by file, kept on disk between processes (parsing every
#: file at each start would add a tenth of a second to each command): None until
#: :func:`use_index` names the file.
_index: dict[str, list] | None = None
_index_file: Path | None = None
_changed: set[str] = set()


def use_index(path: Path) -> None:
    """Keep what :func:`imported_names` reads in ``path`` (JSON); a missing, unreadable or
    damaged file is an empty index."""
    global _index, _index_file
    if _index_file == path:
        return
    _index_file, _index = path, {}
    try:
        loaded = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(loaded, dict):
            _index = loaded
    except (OSError, ValueError):
        pass


def save_index() -> None:
    """Write the index if anything new was read (entries of files gone are dropped); a
    cache folder that cannot be written is left alone."""
    if _index_file is None or _index is None or not _changed:
        return
    keep = {k: v for k, v in _index.items() if k in _changed or os.path.isfile(k)}
    tmp = _index_file.with_name(f"{_index_file.name}.{os.getpid()}.tmp")
    try:
        _index_file.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(keep), encoding="utf-8")
        os.replace(tmp, _index_file)
    except OSError:
        return
    _changed.clear()


def dependencies(path: Path, package: Path | None = None) -> frozenset[Path]:
    """``path`` and every file of ``package`` it imports, transitively (counted imports)."""
    seen = {path}
    todo = [path]
    while todo:
        for dep in imported_files(todo.pop(), package):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return frozenset(seen)


def module_key(path: Path, package: Path | None = None) -> str:
    """The cache key of the compiled functions of file ``path`` (16 hex digits): a hash of
    the sources of its :func:`dependencies`."""
    package = _package(package)
    deps = sorted(dependencies(path, package))
    return _hash(tuple((dep, _stamp(dep)) for dep in deps), package)


@cache
def _hash(deps: tuple[tuple[Path, Stamp], ...], package: Path) -> str:
    digest = hashlib.sha256(SCHEME)
    for dep, _ in deps:
        try:
            label = dep.relative_to(package.parent).as_posix()
        except ValueError:  # a file outside the package (a user's kernels)
            label = dep.name
        digest.update(b"\0" + label.encode() + b"\0")
        digest.update(dep.read_bytes())
    return digest.hexdigest()[:16]


def folder_name(path: Path, package: Path | None = None) -> str:
    """The cache folder of the compiled functions of ``path``: its module and its key."""
    package = _package(package)
    try:
        parts = path.relative_to(package.parent).with_suffix("").parts
        label = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    except ValueError:
        label = path.stem
    return f"{label}-{module_key(path, package)}"


def compiled_files(package: Path | None = None) -> list[Path]:
    """The files of ``package`` that compile steps: those that import ``crnsim.engine.jit``
    and name its ``njit``."""
    package = _package(package)
    jit = package / "engine" / "jit.py"
    return [
        p
        for p in sorted(package.rglob("*.py"))
        if p != jit and b"njit" in p.read_bytes() and jit in imported_files(p, package)
    ]


def kernels_digest(package: Path | None = None) -> str:
    """One hash of the keys of every file of compiled steps, and of where the package is
    (numba's cache is per source file): what a finished warm-up is stamped with. It stays
    the same across an edit that re-keys no compiled step."""
    package = _package(package)
    digest = hashlib.sha256(SCHEME + b"\0" + str(package).encode())
    for path in compiled_files(package):
        digest.update(b"\0" + folder_name(path, package).encode())
    return digest.hexdigest()[:16]
