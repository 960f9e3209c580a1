"""Which code made a result: crnsim's version, a digest of its source and its git commit.

Every result crnsim writes records :func:`code_provenance`: ``scenario.json`` of
``crnsim run``, the metadata of ``runs.parquet`` and ``provenance.json`` of ``crnsim sweep``,
the leaderboard of ``crnsim compare`` and the report of ``crnsim reproduce``. The version
alone does not say enough: between two releases every commit has the same version number,
and an edited checkout keeps it too. The source digest (a hash of every source file of the
package) tells any two codes apart; the commit, when crnsim runs from a git checkout, says
where to find the code again, and ``dirty`` whether the checkout had uncommitted changes.

>>> from crnsim.provenance import code_provenance
>>> sorted(code_provenance())[:2]
['source_digest', 'version']
"""

from __future__ import annotations

import subprocess
from functools import cache
from pathlib import Path
from typing import Any

__all__ = ["code_provenance", "git_state"]


def _git(folder: Path, *args: str) -> str | None:
    """``git -C folder args``'s output, or None (no git, not a checkout, an error, slow)."""
    try:
        done = subprocess.run(
            ["git", "-C", str(folder), *args],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@cache
def git_state() -> dict[str, Any]:
    """``commit`` and ``dirty`` of the git checkout crnsim's source is tracked in, else {}.

    Only a checkout that tracks the package's own files counts (an editable install of a
    clone); a virtual environment that happens to lie inside some repository does not.
    ``dirty`` is true when a tracked file of that checkout has uncommitted changes.
    """
    package = Path(__file__).resolve().parent
    if _git(package, "ls-files", "--error-unmatch", "provenance.py") is None:
        return {}
    commit = _git(package, "rev-parse", "HEAD")
    if not commit:
        return {}
    status = _git(package, "status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def code_provenance() -> dict[str, Any]:
    """``version``, ``source_digest`` and, from a git checkout, ``commit`` and ``dirty``."""
    from crnsim import __version__
    from crnsim.engine.jit import source_digest

    return {"version": __version__, "source_digest": source_digest(), **git_state()}
