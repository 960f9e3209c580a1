"""Reading inputs safely and writing results so that nothing is left half-written or mixed.

Inputs: :func:`read_regular_file` reads a config or sweep file only if it is a regular file of
at most 1 MiB (never a FIFO or a device).

Outputs: a *results folder* is one that crnsim wrote; its manifest ``.crnsim.json`` lists
the files in it. :func:`results_folder` checks ``--out`` before any work (a folder, or one
that can be created, writable, not under /proc, /sys or /dev; a folder of someone else's is
refused, an earlier result needs ``--force`` or ``--resume``), locks it for the command
(``.lock``, fcntl.flock: a second command on it is refused) and, through
:meth:`ResultsFolder.staged`, writes the new results into a staging folder that replaces the
old one in one step (a rename exchange), so readers see the old results or the new ones,
never a mix. Only files crnsim wrote are ever deleted. Files follow the umask.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.errors import ConfigError


def _umask() -> int:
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
        os.fchmod(fd, 0o666 & ~_umask())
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


# --- results folders --------------------------------------------------------------------------

#: The manifest of a results folder: who wrote it and which files it holds.
MANIFEST = ".crnsim.json"
#: The lock file of a results folder (held with fcntl.flock while a command writes).
LOCK = ".lock"
#: The task store of a sweep (crnsim.experiments.store).
STORE = ".store"
#: Folders no results ever go into.
SYSTEM_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))

#: Folders held by this process: path -> lock fd (a second lock of one file would block).
_HELD: dict[str, int] = {}


def _writable(folder: Path) -> str | None:
    """Why ``folder`` cannot take new entries, or None if it can."""
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return "read-only file system"
    except OSError as exc:
        return os_reason(exc)
    if not os.access(folder, os.W_OK | os.X_OK):
        return "not writable (permission denied)"
    return None


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The manifest of ``out``, None if it has none; ConfigError if it is damaged."""
    path = out / MANIFEST
    if not os.path.lexists(path):
        return None
    try:
        doc = json.loads(read_regular_file(path).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        doc = None
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), list):
        raise ConfigError(f"{path}: damaged manifest; move the folder away or delete it")
    return doc


def check_output(out: str | Path, *, force: bool = False, resume: bool = False) -> Path:
    """Raise a one-line ConfigError unless results can go to ``out``; return it as a Path.

    ``out`` must be a folder crnsim wrote (or an empty one), or not exist under a writable
    folder. A folder holding results needs ``force`` (replace them) or ``resume`` (continue
    them); a folder holding anything crnsim did not write is refused in every case.
    """
    try:
        p = Path(out)
        real = Path(os.path.realpath(p))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--out {str(out)!r}: not a valid path ({exc})") from None
    name = f"--out {p}"
    for root in SYSTEM_ROOTS:
        if real == root or root in real.parents:
            raise ConfigError(f"{name}: under {root}, a system folder; choose another --out")
    try:
        probe = real
        while not os.path.lexists(probe):
            probe = probe.parent
        if probe != real:  # ``out`` does not exist yet: its nearest ancestor must be a folder
            if not probe.is_dir():
                raise ConfigError(f"{name}: cannot be created, {probe} is not a folder")
            why = _writable(probe)
            if why:
                raise ConfigError(f"{name}: cannot be created in {probe}: {why}")
            return p
        if not real.is_dir():
            raise ConfigError(f"{name}: exists and is not a folder")
        for folder in (real, real.parent):
            why = _writable(folder)
            if why:
                raise ConfigError(f"{name}: cannot write in {folder}: {why}")
        entries = set(os.listdir(real)) - {LOCK}
        if real not in map(Path, _HELD) and _in_use(real):
            raise ConfigError(
                f"{name}: in use by another crnsim command; wait for it to finish or "
                "choose another --out"
            )
    except OSError as exc:
        raise ConfigError(f"{name}: {os_reason(exc)}") from None
    if not entries:
        return p
    manifest = read_manifest(real)
    if manifest is None:
        raise ConfigError(
            f"{name}: holds files crnsim did not write ({sorted(entries)[0]!r}); choose an "
            "empty or new folder"
        )
    foreign = entries - set(manifest["files"]) - {MANIFEST, STORE}
    if entries == {MANIFEST} and not manifest["files"]:
        return p  # a folder crnsim made that holds nothing yet
    if foreign:
        raise ConfigError(
            f"{name}: holds {sorted(foreign)[0]!r}, which crnsim did not write; move it away "
            "or choose another --out"
        )
    if resume and not force and STORE not in entries:
        raise ConfigError(
            f"{name}: holds results that --resume cannot continue (no task store); --force "
            "replaces them whole"
        )
    if not (force or resume):
        more = "--resume continues them, " if STORE in entries else ""
        raise ConfigError(
            f"{name}: holds the results of an earlier command; {more}--force replaces them whole"
        )
    return p


def _exchange(a: Path, b: Path) -> None:
    """Swap the folders ``a`` and ``b`` in one step (renameat2 RENAME_EXCHANGE on Linux)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        fn = None
    if fn is not None:
        at_fdcwd, rename_exchange = -100, 2
        if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    # No atomic exchange here: two renames (a reader may find ``b`` missing for an instant).
    aside = b.with_name(f".{b.name}.{os.getpid()}.old")
    os.rename(b, aside)
    os.rename(a, b)
    os.rename(aside, a)


class ResultsFolder:
    """A locked results folder; see :func:`results_folder`."""

    def __init__(self, path: Path, manifest: dict[str, Any] | None, keep_store: bool) -> None:
        self.path = path
        self.keep_store = keep_store
        self.old_files: list[str] = list(manifest["files"]) if manifest else []
        self._stage: Path | None = None

    @property
    def store(self) -> Path:
        """The task store of a sweep, ``out/.store``."""
        return self.path / STORE

    def stage(self) -> Path:
        """The staging folder of the new results (created on first call); see :meth:`staged`."""
        if self._stage is None:
            out = self.path
            try:
                stage = tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".stage", dir=out.parent)
                os.chmod(stage, 0o777 & ~_umask())
            except OSError as exc:
                raise ConfigError(
                    f"--out {out}: cannot write the results: {os_reason(exc)}"
                ) from None
            self._stage = Path(stage)
        return self._stage

    def abort(self) -> None:
        """Remove the staging folder; the folder keeps its old results."""
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._stage = None

    def commit(self) -> None:
        """Put the staged results in place of the old ones, in one step (a rename exchange).

        The old results (files crnsim wrote, from the old manifest) are deleted after the
        exchange; the task store moves into the new folder. An OSError (a full disk, ...)
        becomes a one-line ConfigError and leaves the old results as they were.
        """
        if self._stage is None:
            return
        out, stage, old = self.path, self._stage, list(self.old_files)
        swapped = False
        try:
            files = sorted(os.listdir(stage))
            doc = {"written_by": "crnsim", "version": _version(), "files": files}
            write_json(doc, stage / MANIFEST)
            if (out / LOCK).exists():
                os.link(out / LOCK, stage / LOCK)  # the same inode: the lock stays held
            _exchange(stage, out)
            swapped = True  # ``stage`` now holds the old folder
            if self.keep_store and (stage / STORE).exists():
                os.replace(stage / STORE, out / STORE)
            self.old_files = files
        except OSError as exc:
            raise ConfigError(f"--out {out}: cannot write the results: {os_reason(exc)}") from None
        finally:
            if not swapped:
                self.abort()
            else:  # delete what crnsim wrote there, and the folder if nothing else is left
                for name in {*old, MANIFEST, LOCK, STORE}:  # a store not kept is crnsim's
                    _remove_written(stage / name)
                with suppress(OSError):
                    os.rmdir(stage)
                self._stage = None

    @contextmanager
    def staged(self) -> Iterator[Path]:
        """A staging folder: write the results into it; on success it replaces the folder.

        On any error or interrupt the staging folder is removed and the old results stay.
        """
        try:
            yield self.stage()
        except OSError as exc:
            self.abort()
            raise write_error(self.path, exc) from None
        except BaseException:
            self.abort()
            raise
        self.commit()


#: Errors of writing that are the machine's state, not a bug: a full disk, a quota, ...
WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO, errno.EFBIG}
)


def write_error(out: Path, exc: OSError) -> BaseException:
    """A one-line ConfigError for a write that the machine refused; other OSErrors as is."""
    if exc.errno in WRITE_ERRNOS:
        return ConfigError(f"--out {out}: cannot write the results: {os_reason(exc)}")
    return exc


def _remove_written(path: Path) -> None:
    """Remove a file or folder crnsim wrote (a figure, a table, the manifest)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _version() -> str:
    from crnsim import __version__

    return __version__


@contextmanager
def results_folder(
    out: str | Path, *, force: bool = False, resume: bool = False, keep_store: bool = True
) -> Iterator[ResultsFolder]:
    """Check ``out`` (:func:`check_output`), lock it, and yield it as a ResultsFolder.

    With ``keep_store`` (sweeps) the task store moves into the new results; without it
    (``crnsim run``) a store of an earlier sweep goes with the old results.

    A second command on the same folder, while this one holds it, is a one-line
    ConfigError. A folder created here and left without results (the command failed) is
    removed again.
    """
    path = check_output(out, force=force, resume=resume)
    real = os.path.realpath(path)
    if real in _HELD:
        raise ConfigError(f"--out {path}: in use by this process")
    created = not os.path.lexists(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd = _lock(path)
    except OSError as exc:
        raise ConfigError(f"--out {path}: {os_reason(exc)}") from None
    _HELD[real] = fd
    ok = fresh = False
    try:
        for stale in Path(real).parent.glob(f".{Path(real).name}.*.stage"):
            shutil.rmtree(stale, ignore_errors=True)  # left by a killed command on this folder
        manifest = read_manifest(path)
        fresh = manifest is None
        check_output(path, force=force, resume=resume)  # again, now that it is ours
        if manifest is None:
            doc = {"written_by": "crnsim", "version": _version(), "files": []}
            write_json(doc, path / MANIFEST)
        folder = ResultsFolder(
            Path(real), manifest, keep_store
        )  # a symlink to a folder: its target
        try:
            yield folder
        except OSError as exc:
            folder.abort()
            raise write_error(path, exc) from None
        except BaseException:
            folder.abort()
            raise
        folder.commit()  # results staged and not yet in place
        ok = True
    finally:
        del _HELD[real]
        if not ok and fresh and _holds_nothing(path):  # nothing of ours to keep
            for name in (STORE, MANIFEST, LOCK):
                _remove_written(path / name)
            if created:
                with suppress(OSError):
                    os.rmdir(path)
        os.close(fd)


def _in_use(path: Path) -> bool:
    """Whether another process holds the lock of ``path``."""
    try:
        fd = os.open(path / LOCK, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing releases a lock taken here
    return False


def _holds_nothing(path: Path) -> bool:
    """Whether ``path`` holds no results and no finished task, only the lock and manifest."""
    try:
        entries = set(os.listdir(path)) - {MANIFEST, LOCK}
        store = set(os.listdir(path / STORE)) if STORE in entries else set()
    except OSError:
        return False
    return entries <= {STORE} and store <= {"grid.json"}


def _lock(path: Path) -> int:
    """An exclusive flock on ``path/.lock``; ConfigError if another process holds it."""
    while True:
        fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ConfigError(
                f"--out {path}: in use by another crnsim command; wait for it to finish or "
                "choose another --out"
            ) from None
        try:
            same = os.stat(path / LOCK).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the lock file was replaced while we waited: lock the new one
