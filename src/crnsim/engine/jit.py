"""The one decorator every compiled step uses: numba's ``njit``, or the plain function.

numba is a core dependency, so the steps are compiled wherever crnsim is installed. If numba
is installed but cannot be imported (a numba release that refuses this numpy, say), crnsim
says so once, in one line, and runs the very same functions as plain Python: slower, with
the same results. ``NUMBA_DISABLE_JIT=1`` gives that pure-Python form on purpose, for
stepping through a kernel in a debugger; every compiled function's Python body is also at
``fn.py_func``.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def _load() -> tuple[Any, str | None]:
    try:
        import numba
    except Exception as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return None, f"{type(exc).__name__}: {reason}"
    return numba, None


_numba, IMPORT_ERROR = _load()

#: What numba raises when it cannot compile a function for the arguments it was given (a
#: user's kernel that does not type-check, say): an empty tuple without numba.
COMPILE_ERRORS: tuple[type[Exception], ...] = (
    (_numba.core.errors.NumbaError,) if _numba is not None else ()
)

#: Whether the steps are compiled (numba imported, and NUMBA_DISABLE_JIT not set).
COMPILED = _numba is not None and os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")

if IMPORT_ERROR is not None:
    warnings.warn(
        f"crnsim: numba could not be imported ({IMPORT_ERROR}); running the engine as plain "
        "Python (same results, much slower). Reinstall numba to fix: pip install -U numba",
        RuntimeWarning,
        stacklevel=2,
    )


def cache_dir() -> str:
    """Where compiled steps are cached: a folder per file of steps, keyed by what they call.

    numba checks a cached function against its own file only, not against the compiled
    functions it calls in other files, so a kernel compiled against an older step would be
    reused, silently. Each file's compiled functions therefore live in a folder of their
    own below this one, named by a hash of the file's source and of every crnsim module it
    imports, transitively (:mod:`crnsim.engine.cache_keys`): an edit recompiles what can
    call the edited code, and nothing else. The folder is below ``NUMBA_CACHE_DIR`` if
    set, else the user's cache.
    """
    root = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "crnsim"
    )
    return os.path.join(root, "kernels")


def function_cache_dir(fn: Callable[..., Any]) -> str:
    """The cache folder of compiled function ``fn``: its file's folder below
    :func:`cache_dir`. A function without a source file (typed at a prompt, say) gets a
    folder keyed by all of crnsim's source."""
    from crnsim.engine import cache_keys

    code = getattr(fn, "__code__", None)
    path = Path(code.co_filename) if code is not None else None
    if path is None or not path.is_file():
        return os.path.join(cache_dir(), f"no-file-{source_digest()}")
    cache_keys.use_index(Path(cache_dir()) / "imports.json")
    folder = cache_keys.folder_name(path.resolve())
    cache_keys.save_index()
    return os.path.join(cache_dir(), folder)


@cache
def source_digest() -> str:
    """A hash of every source file of the package (16 hex digits): what makes results.

    It is part of a grid's fingerprint and of what a Dask worker must match, so that stored
    or remote results from other code (an upgrade, or an edit that keeps the version number)
    are never mixed with this code's. (The compiled code is keyed more finely, file by
    file: :func:`cache_dir`.)
    """
    package = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@contextmanager
def _cache_location(fn: Callable[..., Any]) -> Any:
    config = _numba.core.config
    before = config.CACHE_DIR
    config.CACHE_DIR = function_cache_dir(fn)
    try:
        yield
    finally:
        config.CACHE_DIR = before


def njit(fn: F | None = None, *, inline: bool = False, cache: bool = True) -> Any:
    """Compile ``fn`` with numba (cached on disk, no fastmath), or return it unchanged.

    ``inline=True`` inlines a small step into its callers (numba's ``inline="always"``).
    Without fastmath every compiled step does the arithmetic in the order written, so a
    run's results do not depend on the machine's vector width. ``cache=False`` keeps the
    compiled code in memory only: for a function specialised on compiled functions passed
    as arguments (numba cannot find those specialisations on disk again, and would add a
    file to its cache for each process).
    """
    if fn is None:
        return lambda f: njit(f, inline=inline, cache=cache)
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    options = {"inline": "always"} if inline else {}
    if not cache:
        return _numba.njit(cache=False, nogil=True, **options)(fn)
    with _cache_location(fn):
        return _numba.njit(cache=True, nogil=True, **options)(fn)
