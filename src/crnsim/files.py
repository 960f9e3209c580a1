"""Files read and written safely: atomic writes with the umask's mode, and regular inputs.

:func:`write_atomic` writes a file through a temporary file beside it and a rename, so a
reader never sees it half-written; :func:`read_regular_file` reads a config or sweep file only
if it is a regular file of at most 1 MiB (never a FIFO or a device); :func:`check_new_file`
checks a single output file (an animation) before any work, and :func:`new_file` writes it
so that nothing of it is left behind if the writing fails or is killed. Below everything that
writes results (:mod:`crnsim.io`, the figures, the reports).
"""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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


#: Folders no output ever goes into.
SYSTEM_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))


def check_new_file(path: Path, *, force: bool, what: str) -> None:
    """A one-line ConfigError unless a new file can be written at ``path``, named ``what``.

    Checked before any work: ``path`` is not a folder, not under /proc, /sys or /dev; an
    existing entry is replaced only with ``force``, and only if it is a regular file or a
    link (a FIFO or a device never is); the nearest existing folder above it is writable.
    """
    name = f"{what} {path}"
    try:
        real = Path(os.path.realpath(path))
        for root in SYSTEM_ROOTS:
            if real == root or root in real.parents:
                raise ConfigError(f"{name}: under {root}, a system folder; choose another file")
        if os.path.isdir(path):
            raise ConfigError(f"{name}: is a folder; give a file name")
        if os.path.lexists(path):
            mode = os.lstat(path).st_mode
            if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
                raise ConfigError(f"{name}: exists and is not a regular file; remove it")
            if not force:
                raise ConfigError(f"{name}: exists; --force replaces it")
        probe = real.parent
        while not os.path.lexists(probe):
            probe = probe.parent
        if not probe.is_dir():
            raise ConfigError(f"{name}: cannot be created, {probe} is not a folder")
        if os.statvfs(probe).f_flag & os.ST_RDONLY:
            raise ConfigError(f"{name}: cannot be created in {probe}: read-only file system")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise ConfigError(f"{name}: cannot be created in {probe}: permission denied")
    except ConfigError:
        raise
    except OSError as exc:
        raise ConfigError(f"{name}: {os_reason(exc)}") from None
    except ValueError as exc:  # an embedded NUL byte
        raise ConfigError(f"{what} {str(path)!r}: not a valid path ({exc})") from None


@contextmanager
def new_file(path: Path, *, replace: bool) -> Iterator[str]:
    """A path to write the file ``path`` through; it appears at ``path`` in one step when the
    block ends, and nothing is left when the block fails, is interrupted or is killed.

    On Linux the path is that of an unnamed file (O_TMPFILE, reached as /proc/PID/fd/N, by
    this process or a program it starts), given its name only when it is whole: without
    ``replace`` it is linked at ``path`` (FileExistsError if something appeared there since);
    with it, linked beside and renamed over ``path``. Where there are no unnamed files, a
    temporary file beside ``path``, removed on failure (a SIGKILL leaves it).
    """
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(folder, os.O_TMPFILE | os.O_RDWR | os.O_CLOEXEC, 0o666)  # umask applies
    except (AttributeError, OSError):
        fd = -1
    if fd < 0:
        tfd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                                    dir=folder)  # fmt: skip
        try:
            os.fchmod(tfd, 0o666 & ~current_umask())
        finally:
            os.close(tfd)
        try:
            yield tmp
            if not replace and os.path.lexists(path):
                raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(path))
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        return
    try:
        unnamed = f"/proc/{os.getpid()}/fd/{fd}"
        yield unnamed
        # linkat(AT_SYMLINK_FOLLOW) names the file (os.link uses it only with a dir_fd).
        dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        try:
            if not replace:
                os.link(unnamed, path.name, dst_dir_fd=dir_fd, follow_symlinks=True)
                return
            tmp = f".{path.name}.{os.getpid()}.{fd}.tmp"
            os.link(unnamed, tmp, dst_dir_fd=dir_fd, follow_symlinks=True)
            try:
                os.replace(tmp, path.name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
            except BaseException:
                os.unlink(tmp, dir_fd=dir_fd)
                raise
        finally:
            os.close(dir_fd)
    finally:
        os.close(fd)
