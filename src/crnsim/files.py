"""Files read and written safely: atomic writes with the umask's mode, and regular inputs.

:func:`write_atomic` writes a file through a temporary file beside it and a rename, so a
reader never sees it half-written; :func:`read_regular_file` reads a config or sweep file only
if it is a regular file of at most 1 MiB (never a FIFO or a device). Below everything that
writes results (:mod:`crnsim.io`, the figures, the reports).
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError


def current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: Path, write: Callable[[Path], Any]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    The file gets the mode the umask gives a new file (tempfile alone would make it 0600).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
    finally:
        os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_parquet(df: pd.DataFrame, path: Path) -> None:
    """Write ``df`` to ``path`` as Parquet, atomically."""
    write_atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


def write_json(obj: Any, path: Path) -> None:
    """Write ``obj`` to ``path`` as indented JSON, atomically."""
    write_atomic(path, lambda tmp: tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n"))


#: Largest config or sweep file crnsim reads (bytes).
MAX_CONFIG_BYTES = 2**20


def os_reason(exc: OSError) -> str:
    """The one-line reason of an OSError ('no such file or directory', ...)."""
    text = exc.strerror or str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def read_regular_file(path: str | Path, max_bytes: int = MAX_CONFIG_BYTES) -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``max_bytes``.

    Opened with O_NONBLOCK (a FIFO neither blocks the open nor is read) and checked with
    fstat before any read, so a device, a FIFO or a socket is refused, never read. Every
    failure is a one-line :class:`ConfigError` naming the path and the reason.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot open: {os_reason(exc)}") from None
    except ValueError as exc:  # an embedded NUL byte
        raise ConfigError(f"{p!r}: not a valid path ({exc})") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ConfigError(f"{p}: is a directory, not a file")
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{p}: not a regular file (a device, FIFO or socket)")
        if info.st_size > max_bytes:
            raise ConfigError(f"{p}: too large ({info.st_size} bytes; at most {max_bytes})")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > max_bytes:
            raise ConfigError(f"{p}: too large (more than {max_bytes} bytes)")
        return b"".join(chunks)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {os_reason(exc)}") from None
    finally:
        os.close(fd)
