"""Writing results so that nothing is left half-written, mixed, or deleted that is not ours.

The atomic writes and the reading of regular files are :mod:`crnsim.files` (their names are
also importable from here). A *results folder* is one that crnsim wrote; its manifest
``.crnsim.json`` lists the files in it. :func:`results_folder` checks ``--out`` before any
work (a folder, or one that can be created, writable, not under /proc, /sys or /dev; a
folder of someone else's is refused, an earlier result needs ``--force`` or ``--resume``),
locks it for the command (``.lock``, fcntl.flock: a second command on it is refused) and,
through :meth:`ResultsFolder.staged`, writes the new results into a staging folder that
replaces the old one in one step (a rename exchange), so readers see the old results or the
new ones, never a mix. Only files crnsim wrote are ever deleted, and only there: what crnsim
owns, and how it tells, is :mod:`crnsim.ownership`. Files follow the umask.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from crnsim.errors import ConfigError
from crnsim.files import (
    MAX_CONFIG_BYTES,
    SYSTEM_ROOTS,
    current_umask,
    os_reason,
    read_regular_file,
    write_atomic,
    write_json,
    write_parquet,
)
from crnsim.ownership import (
    INSIDE_PREFIX,
    LOCK,
    MANIFEST,
    MARKER,
    STAGE_SUFFIX,
    STORE,
    changed_files,
    check_manifest,
    clear_store,
    exchange,
    fingerprint,
    in_use,
    lock_folder,
    not_a_lock,
    own_entries,
    remove_listed,
    remove_replaced,
    remove_stale,
    stage_prefix,
    store_problem,
    unchanged,
    write_marker,
)

__all__ = [
    "MAX_CONFIG_BYTES",
    "ResultsFolder",
    "check_output",
    "os_reason",
    "read_manifest",
    "read_regular_file",
    "results_folder",
    "write_atomic",
    "write_json",
    "write_parquet",
]


# --- results folders --------------------------------------------------------------------------

#: Folders held by this process: path -> lock fd (a second lock of one file would block).
_HELD: dict[str, int] = {}


def _note(message: str) -> None:
    print(f"crnsim: note: {message}", file=sys.stderr, flush=True)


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
    """The manifest of ``out``, None if it has none; ConfigError if it is damaged.

    Its entries must be plain names (:func:`crnsim.ownership.check_manifest`): a manifest
    listing ``../file``, an absolute path or anything but a list of names is damaged.
    """
    path = out / MANIFEST
    if not os.path.lexists(path):
        return None
    try:
        doc = json.loads(read_regular_file(path).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        doc = None
    return check_manifest(doc, path)


def mount_point(real: Path) -> bool:
    """Whether the folder ``real`` is a mount point (its staging folder goes inside it)."""
    try:
        return os.path.ismount(real)
    except OSError:
        return False


def check_output(out: str | Path, *, force: bool = False, resume: bool = False) -> Path:
    """Raise a one-line ConfigError unless results can go to ``out``; return it as a Path.

    ``out`` must be a folder crnsim wrote (or an empty one), or not exist under a writable
    folder. A folder holding results needs ``force`` (replace them) or ``resume`` (continue
    them); a folder holding anything crnsim did not write is refused in every case, and so
    is one whose listed files changed since crnsim wrote them (they would be replaced).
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
        # A mount point is staged inside itself: its parent need not be writable.
        for folder in (real,) if mount_point(real) else (real, real.parent):
            why = _writable(folder)
            if why:
                raise ConfigError(f"{name}: cannot write in {folder}: {why}")
        if os.path.lexists(real / LOCK) and not stat.S_ISREG(os.lstat(real / LOCK).st_mode):
            raise ConfigError(not_a_lock(p))
        entries = set(os.listdir(real)) - own_entries(real)
        if str(real) not in _HELD and in_use(real / LOCK):
            raise ConfigError(
                f"{name}: in use by another crnsim command; wait for it to finish or "
                "choose another --out"
            )
        why = store_problem(real / STORE) if STORE in entries else None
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
    if why:
        raise ConfigError(f"{name}: {why}")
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
    changed = changed_files(real, manifest)
    if changed:
        raise ConfigError(
            f"{name}: holds {changed[0]!r}, which is not the file crnsim wrote there (changed "
            "or replaced since); move it away or choose another --out"
        )
    return p


def _make_stage(out: Path) -> tuple[Path, int, bool]:
    """A new staging folder of ``out``, its marker's locked fd, and whether it is inside.

    Beside ``out`` (so that one rename exchange puts it in place), with a hard link of the
    lock (the same inode: the lock stays held after the exchange). If ``out`` is on another
    mount than its parent (the link fails with EXDEV, or ``out`` is a mount point), inside it.
    """
    if not mount_point(out):
        stage = Path(tempfile.mkdtemp(prefix=stage_prefix(out.name), suffix=STAGE_SUFFIX,
                                      dir=out.parent))  # fmt: skip
        fd = -1
        try:
            fd = write_marker(stage, out, "new")
            if os.path.lexists(out / LOCK):
                os.link(out / LOCK, stage / LOCK)
            os.chmod(stage, 0o777 & ~current_umask())
            return stage, fd, False
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            if fd >= 0:
                os.close(fd)
            if exc.errno != errno.EXDEV:
                raise
    stage = Path(tempfile.mkdtemp(prefix=INSIDE_PREFIX, suffix=STAGE_SUFFIX, dir=out))
    try:
        fd = write_marker(stage, out, "new")
        os.chmod(stage, 0o777 & ~current_umask())
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return stage, fd, True


def _empty_manifest() -> dict[str, Any]:
    return {"written_by": "crnsim", "version": _version(), "files": [], "written": {}}


class ResultsFolder:
    """A locked results folder; see :func:`results_folder`."""

    def __init__(self, path: Path, manifest: dict[str, Any] | None, keep_store: bool) -> None:
        self.path = path
        self.keep_store = keep_store
        self.old: dict[str, Any] = manifest or _empty_manifest()
        self._stage: Path | None = None
        self._marker = -1
        self._inside = False

    @property
    def store(self) -> Path:
        """The task store of a sweep, ``out/.store``."""
        return self.path / STORE

    def stage(self) -> Path:
        """The staging folder of the new results (created on first call); see :meth:`staged`."""
        if self._stage is None:
            try:
                self._stage, self._marker, self._inside = _make_stage(self.path)
            except OSError as exc:
                raise ConfigError(
                    f"--out {self.path}: cannot write the results: {os_reason(exc)}"
                ) from None
        return self._stage

    def _release(self) -> None:
        if self._marker >= 0:
            os.close(self._marker)
        self._stage, self._marker = None, -1

    def abort(self) -> None:
        """Remove the staging folder; the folder keeps its old results."""
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._release()

    def commit(self) -> None:
        """Put the staged results in place of the old ones (a rename exchange: one step).

        The old results (files crnsim wrote, from the old manifest, still as it wrote them)
        are deleted after the exchange; the task store moves into the new folder. An OSError
        (a full disk, ...) becomes a one-line ConfigError and leaves the old results as
        they were. The manifest records a fingerprint of each new file.
        """
        if self._stage is None:
            return
        out, stage = self.path, self._stage
        try:
            files = sorted(set(os.listdir(stage)) - {MARKER, LOCK, MANIFEST})
            doc = {
                **_empty_manifest(),
                "files": files,
                "written": {n: fingerprint(stage / n) for n in files},
            }
            kept = self._commit_inside(doc) if self._inside else self._commit_exchange(doc)
            self.old = doc
        except OSError as exc:
            raise ConfigError(f"--out {out}: cannot write the results: {os_reason(exc)}") from None
        finally:
            self.abort()  # a stage not put in place (after a commit, nothing is left)
        for name in kept:
            _note(f"kept {name}: crnsim did not write it, or it changed since; move it away")

    def _commit_exchange(self, doc: dict[str, Any]) -> list[str]:
        out, stage = self.path, self._stage
        assert stage is not None
        write_json(doc, stage / MANIFEST)
        old_marker = write_marker(out, out, "old")  # swapped out with the old results
        try:
            exchange(stage, out)
        except BaseException:
            os.close(old_marker)
            with suppress(OSError):
                os.unlink(out / MARKER)
            raise
        # ``stage`` now holds the old results, ``out`` the new ones: nothing left to abort.
        self._release()
        try:
            with suppress(OSError):
                os.unlink(out / MARKER)  # the new results' marker, that of the stage
            if self.keep_store and stat.S_ISDIR(_lstat_mode(stage / STORE)):
                with suppress(OSError):
                    os.replace(stage / STORE, out / STORE)
            kept = remove_replaced(stage, self.old)
        finally:
            os.close(old_marker)
        return [str(stage / name) for name in kept]

    def _commit_inside(self, doc: dict[str, Any]) -> list[str]:
        """Move the new files into ``out`` one by one (``out`` is a mount point)."""
        out, stage, old = self.path, self._stage, self.old
        assert stage is not None
        written = old.get("written", {})
        clash = [
            n
            for n in doc["files"]
            if os.path.lexists(out / n)
            and (n not in old["files"] or not unchanged(out / n, written.get(n)))
        ]
        if clash:
            raise ConfigError(
                f"--out {out}: holds {clash[0]!r}, which is not the file crnsim wrote there "
                "(changed or replaced since); move it away and run again"
            )
        both = {
            **doc,
            "files": sorted({*old["files"], *doc["files"]}),
            "written": {**written, **doc["written"]},
        }
        write_json(both, stage / MANIFEST)  # until the moves are done, both sets are ours
        os.replace(stage / MANIFEST, out / MANIFEST)
        for name in doc["files"]:
            os.replace(stage / name, out / name)
        kept = remove_listed(out, old, set(old["files"]) - set(doc["files"]))
        if not self.keep_store:
            kept += clear_store(out / STORE)
        write_json(doc, stage / MANIFEST)  # files kept are no longer crnsim's
        os.replace(stage / MANIFEST, out / MANIFEST)
        return [str(out / name) for name in kept]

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


def _lstat_mode(path: Path) -> int:
    try:
        return os.lstat(path).st_mode
    except OSError:
        return 0


#: Errors of writing that are the machine's state, not a bug: a full disk, a quota, ...
WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO, errno.EFBIG}
)


def write_error(out: Path, exc: OSError) -> BaseException:
    """A one-line ConfigError for a write that the machine refused; other OSErrors as is."""
    if exc.errno in WRITE_ERRNOS:
        return ConfigError(f"--out {out}: cannot write the results: {os_reason(exc)}")
    return exc


def _version() -> str:
    from crnsim import __version__

    return __version__


@contextmanager
def results_folder(
    out: str | Path, *, force: bool = False, resume: bool = False, keep_store: bool = True
) -> Iterator[ResultsFolder]:
    """Check ``out`` (:func:`check_output`), lock it, and yield it as a ResultsFolder.

    With ``keep_store`` (sweeps) the task store moves into the new results; without it
    (``crnsim run``) a store of an earlier sweep goes with the old results (crnsim's files
    in it only).

    A second command on the same folder, while this one holds it, is a one-line
    ConfigError. A folder created here and left without results (the command failed) is
    removed again. Staging folders that a killed command left for this folder are removed
    (:func:`crnsim.ownership.remove_stale`).
    """
    path = check_output(out, force=force, resume=resume)
    real = os.path.realpath(path)
    if real in _HELD:
        raise ConfigError(f"--out {path}: in use by this process")
    created = not os.path.lexists(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd = lock_folder(path)
    except OSError as exc:
        raise ConfigError(f"--out {path}: {os_reason(exc)}") from None
    _HELD[real] = fd
    ok = fresh = False
    try:
        try:
            notes = remove_stale(Path(real))  # left by a killed command on this folder
        except OSError as exc:
            raise ConfigError(f"--out {path}: {os_reason(exc)}") from None
        for line in notes:
            _note(line)
        manifest = read_manifest(path)
        fresh = manifest is None
        check_output(path, force=force, resume=resume)  # again, now that it is ours
        if manifest is None:
            write_json(_empty_manifest(), path / MANIFEST)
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
        with _signals_held():  # a second Ctrl-C must not cut the cleanup short
            _clean_up(path, ok=ok, fresh=fresh, created=created)
        os.close(fd)


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back until the block ends, then delivered (main thread only;
    not a signal mask: numba's threads would take the signal for the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        got.append(signum)

    before: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is not None:  # None: set outside Python, cannot be put back
            before[sig] = signal.signal(sig, hold)
    try:
        yield
    finally:
        for number, handler in before.items():
            signal.signal(number, handler)
        for number in dict.fromkeys(got):
            signal.raise_signal(number)


def _clean_up(path: Path, *, ok: bool, fresh: bool, created: bool) -> None:
    """After a failure: our files go from a folder holding nothing else (it too, if new)."""
    if ok or not fresh or not _holds_nothing(path):  # results, or files of ours to keep
        return
    # Best effort: a permission changed meanwhile must not hide the error raised.
    with suppress(OSError):
        clear_store(path / STORE)
    for name in (MANIFEST, LOCK):
        with suppress(OSError):
            (path / name).unlink(missing_ok=True)
    if created:
        with suppress(OSError):
            os.rmdir(path)


def _holds_nothing(path: Path) -> bool:
    """Whether ``path`` holds no results and no finished task, only the lock and manifest."""
    try:
        entries = set(os.listdir(path)) - {MANIFEST, LOCK}
        store = set(os.listdir(path / STORE)) if STORE in entries else set()
    except OSError:
        return False
    return entries <= {STORE} and store <= {"grid.json"}
