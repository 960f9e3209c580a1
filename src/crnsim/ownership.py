"""What crnsim owns on disk, so that it deletes only what it wrote, and only there.

Three kinds of things are crnsim's beside or inside a results folder ``OUT``:

- *Staging folders*: ``.OUT.crnsim-XXXXXXXX.stage`` beside ``OUT`` (or
  ``OUT/.crnsim.XXXXXXXX.stage`` inside it when ``OUT`` is a mount point). Each holds a
  marker file, ``.crnsim-stage``, naming the exact folder it stages for (its real path), the
  process and host that made it, and its role (``new``: results being written; ``old``: the
  results being replaced). The process that made it holds an flock on the marker while it
  lives, so a stage is *stale* only if its marker is crnsim's, names this very folder, and
  no process holds it; only then is it removed (:func:`remove_stale`). The name is matched
  exactly, never as a glob of the user's text, and a folder without a marker is never
  touched (a user's ``.OUT.mybackup.stage`` is theirs).
- *Files listed in the manifest*: plain names only (:func:`check_manifest`), each with the
  size, inode and modification time it had when crnsim wrote it, and a SHA-256 for files of
  at most HASH_BYTES (:func:`fingerprint`). A listed file is deleted only if it is still
  that file (:func:`unchanged`); one that was replaced or edited since is kept.
- *The task store*, ``OUT/.store``: only the names in STORE_FILE, regular files, are
  crnsim's; the store is cleared file by file (:func:`clear_store`), never followed through
  a symbolic link.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import socket
import stat
from pathlib import Path
from typing import Any

from crnsim.errors import ConfigError

#: The marker file of a staging folder (and, for an instant, of a folder being replaced).
MARKER = ".crnsim-stage"
#: The manifest of a results folder.
MANIFEST = ".crnsim.json"
#: The lock file of a results folder.
LOCK = ".lock"
#: The task store of a sweep.
STORE = ".store"
#: Names crnsim writes into a task store: task files, the temporary files of atomic writes,
#: and the grid's fingerprint. Every file a store holds must match STORE_FILE.
TASK_FILE = re.compile(r"g\d{3,}-r\d{6,}\.parquet")
TMP_FILE = re.compile(r"\..+\.tmp")
STORE_FILE = re.compile(rf"grid\.json|{TASK_FILE.pattern}|{TMP_FILE.pattern}")
#: Files up to this size also get a SHA-256 in the manifest (a copy still verifies).
HASH_BYTES = 16 * 2**20

#: The random part of a staging folder's name (tempfile.mkdtemp's alphabet).
_RANDOM = r"[a-z0-9_]{8}"
#: A staging folder inside a results folder (a mount point).
INSIDE_PREFIX, STAGE_SUFFIX = ".crnsim.", ".stage"
_INSIDE = re.compile(re.escape(INSIDE_PREFIX) + _RANDOM + re.escape(STAGE_SUFFIX))
#: Names a manifest may not list: crnsim's own machinery.
_RESERVED = frozenset({MANIFEST, LOCK, STORE, MARKER})
_NAME_MAX = 200


def stage_prefix(name: str) -> str:
    """The start of the name of a staging folder beside the folder ``name``.

    The folder's own name, unless too long for a file name, then a hash of it.
    """
    if len(os.fsencode(name)) > _NAME_MAX:
        name = hashlib.sha256(os.fsencode(name)).hexdigest()[:32]
    return f".{name}.crnsim-"


def is_stage_name(entry: str, name: str) -> bool:
    """Whether ``entry`` is exactly the name of a staging folder of the folder ``name``."""
    pattern = re.escape(stage_prefix(name)) + _RANDOM + re.escape(STAGE_SUFFIX)
    return re.fullmatch(pattern, entry) is not None


def plain_name(name: object) -> bool:
    """Whether ``name`` is a plain file name: a string, not empty, no ``/`` or NUL, not
    ``.`` or ``..``."""
    return (
        isinstance(name, str)
        and name not in ("", ".", "..")
        and "/" not in name
        and "\0" not in name
    )


def check_manifest(doc: object, path: Path) -> dict[str, Any]:
    """``doc`` if it is a valid manifest; a one-line "damaged manifest" ConfigError if not.

    ``files`` must be a list of distinct plain names, none of crnsim's machinery; ``written``
    (absent in manifests of older versions) maps listed names to fingerprints.
    """
    bad = ConfigError(f"{path}: damaged manifest; move the folder away or delete it")
    if not isinstance(doc, dict):
        raise bad
    files, written = doc.get("files"), doc.get("written", {})
    if not isinstance(files, list) or not all(plain_name(f) for f in files):
        raise bad
    if len(set(files)) != len(files) or _RESERVED & set(files):
        raise bad
    if not isinstance(written, dict) or not set(written) <= set(files):
        raise bad
    for fp in written.values():
        if not isinstance(fp, dict) or not all(
            isinstance(fp.get(k), int) and not isinstance(fp.get(k), bool)
            for k in ("size", "ino", "mtime_ns")
        ):
            raise bad
        if not isinstance(fp.get("sha256", ""), str):
            raise bad
    return doc


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(2**20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def fingerprint(path: Path) -> dict[str, Any]:
    """What identifies the file crnsim just wrote at ``path``: size, inode, mtime, and a
    SHA-256 if it is a regular file of at most HASH_BYTES."""
    info = os.lstat(path)
    fp: dict[str, Any] = {"size": info.st_size, "ino": info.st_ino, "mtime_ns": info.st_mtime_ns}
    if stat.S_ISREG(info.st_mode) and info.st_size <= HASH_BYTES:
        fp["sha256"] = _sha256(path)
    return fp


def unchanged(path: Path, fp: dict[str, Any] | None) -> bool:
    """Whether ``path`` is still the regular file of fingerprint ``fp`` (never a link).

    The same size, and the same inode and mtime, or (files of at most HASH_BYTES) the same
    contents. Without a fingerprint (a manifest of an older version), nothing verifies.
    """
    try:
        info = os.lstat(path)
    except OSError:
        return False
    if fp is None or not stat.S_ISREG(info.st_mode) or info.st_size != fp["size"]:
        return False
    if (info.st_ino, info.st_mtime_ns) == (fp["ino"], fp["mtime_ns"]):
        return True
    try:
        return "sha256" in fp and _sha256(path) == fp["sha256"]
    except OSError:
        return False


def changed_files(folder: Path, manifest: dict[str, Any]) -> list[str]:
    """The files ``manifest`` lists that are in ``folder`` but are not those crnsim wrote."""
    written = manifest.get("written", {})
    return [
        name
        for name in manifest["files"]
        if os.path.lexists(folder / name) and not unchanged(folder / name, written.get(name))
    ]


def remove_listed(
    folder: Path, manifest: dict[str, Any], names: set[str] | None = None
) -> list[str]:
    """Delete the files ``manifest`` lists in ``folder`` (or those of them in ``names``) that
    are still the ones crnsim wrote; the names of those kept, changed since."""
    written, kept = manifest.get("written", {}), []
    for name in manifest["files"]:
        if names is not None and name not in names:
            continue
        path = folder / name
        if not os.path.lexists(path):
            continue
        if not unchanged(path, written.get(name)):
            kept.append(name)
            continue
        try:
            os.unlink(path)
        except OSError:
            kept.append(name)
    return kept


def store_problem(store: Path) -> str | None:
    """Why the task store ``store`` is not all crnsim's, or None if it is (or is absent)."""
    try:
        info = os.lstat(store)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(info.st_mode):
        return f"{STORE} is a symbolic link, which crnsim never makes; remove it"
    if not stat.S_ISDIR(info.st_mode):
        return f"{STORE} is not a folder; remove it"
    for name in sorted(os.listdir(store)):
        if not STORE_FILE.fullmatch(name):
            return f"holds {STORE}/{name}, which crnsim did not write; move it away"
        if not stat.S_ISREG(os.lstat(store / name).st_mode):
            return f"{STORE}/{name} is not a task file crnsim wrote (a folder or a link); remove it"
    return None


def clear_store(store: Path) -> list[str]:
    """Delete crnsim's files in the task store ``store``, then the store if it is empty.

    Only regular files named as in STORE_FILE are deleted; a ``store`` that is a symbolic
    link is unlinked, never followed. Returns the names kept (not crnsim's).
    """
    try:
        info = os.lstat(store)
    except FileNotFoundError:
        return []
    if not stat.S_ISDIR(info.st_mode):
        if stat.S_ISLNK(info.st_mode):
            os.unlink(store)
            return []
        return [STORE]
    kept = []
    for name in sorted(os.listdir(store)):
        path = store / name
        if STORE_FILE.fullmatch(name) and stat.S_ISREG(os.lstat(path).st_mode):
            path.unlink(missing_ok=True)
        else:
            kept.append(f"{STORE}/{name}")
    if not kept:
        os.rmdir(store)
    return kept


# --- markers ---------------------------------------------------------------------------------


def write_marker(folder: Path, target: Path, role: str) -> int:
    """Write ``folder/.crnsim-stage`` naming ``target``; return its fd, flocked (keep it open
    while the folder is in use: a stage whose marker is locked is never removed)."""
    fd = os.open(
        folder / MARKER, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666
    )
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        doc = {
            "written_by": "crnsim",
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "target": str(target),
            "role": role,
        }
        os.write(fd, (json.dumps(doc) + "\n").encode())
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_small_json(path: Path, limit: int = 2**20) -> Any:
    """The JSON document in ``path``, a regular file of at most ``limit`` bytes (never a
    link, a FIFO or a device); None if it is missing, not such a file, or not JSON."""
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_NOCTTY | os.O_CLOEXEC
    try:
        fd = os.open(path, flags)
    except (OSError, ValueError):
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
            return None
        data = b""
        while len(data) <= limit and (chunk := os.read(fd, limit + 1 - len(data))):
            data += chunk
        return json.loads(data.decode("utf-8")) if len(data) <= limit else None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    finally:
        os.close(fd)


def in_use(path: Path) -> bool:
    """Whether a process holds an flock on the regular file ``path`` (never blocks)."""
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_NOCTTY | os.O_CLOEXEC
    try:
        fd = os.open(path, flags)
    except OSError:
        return False
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # closing releases a lock taken here
    return False


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of the folder ``folder`` (not a link) if it is crnsim's, else None."""
    try:
        if not stat.S_ISDIR(os.lstat(folder).st_mode):
            return None
    except OSError:
        return None
    doc = read_small_json(folder / MARKER, 65536)
    if not isinstance(doc, dict) or doc.get("written_by") != "crnsim":
        return None
    if doc.get("role") not in ("new", "old") or not isinstance(doc.get("target"), str):
        return None
    return doc


def _stage_of(folder: Path, target: Path) -> bool:
    """Whether ``folder`` is a staging folder crnsim made for ``target``."""
    doc = read_marker(folder)
    return doc is not None and doc["target"] == str(target)


def own_entries(out: Path) -> set[str]:
    """Entries of the results folder ``out`` that are crnsim's machinery, not results: its
    lock, a marker, and its inside staging folders (marked, for ``out``, not in use)."""
    found = {LOCK}
    with_marker = os.path.lexists(out / MARKER) and stat.S_ISREG(os.lstat(out / MARKER).st_mode)
    if with_marker:
        found.add(MARKER)
    for entry in os.listdir(out):
        if _INSIDE.fullmatch(entry) and _stage_of(out / entry, out):
            found.add(entry)
    return found


def remove_stale(out: Path) -> list[str]:
    """Remove the stale staging folders of the results folder ``out`` (a real path, locked
    by this process), beside and inside it; one-line notes of what was kept.

    A stage of role ``new`` held results not yet in place: it is removed whole. A stage of
    role ``old`` held results being replaced: only the files its manifest lists and that
    are unchanged, its manifest, lock and store files are deleted.
    """
    notes: list[str] = []
    candidates = [out.parent / e for e in os.listdir(out.parent) if is_stage_name(e, out.name)]
    candidates += [out / e for e in os.listdir(out) if _INSIDE.fullmatch(e)]
    for folder in candidates:
        doc = read_marker(folder)
        if doc is None or doc["target"] != str(out) or in_use(folder / MARKER):
            continue
        if doc["role"] == "new":
            shutil.rmtree(folder, ignore_errors=True)
            continue
        kept = remove_replaced(folder)
        if kept:
            notes.append(
                f"kept {folder}: it holds {kept[0]!r}, not a file crnsim wrote there "
                "(changed since); move it away"
            )
    if read_marker(out) is not None and not in_use(out / MARKER):
        os.unlink(out / MARKER)
    return notes


def remove_replaced(folder: Path, manifest: dict[str, Any] | None = None) -> list[str]:
    """Delete a folder of replaced results (crnsim's files only), then the folder if empty.

    ``manifest`` is that of the replaced results (read from ``folder`` if not given); the
    names kept are returned. Errors (a permission changed meanwhile) keep files, never raise.
    """
    kept: list[str] = []
    try:
        if manifest is None:
            try:
                manifest = check_manifest(read_small_json(folder / MANIFEST), folder)
            except ConfigError:
                manifest = None
        if manifest is not None:
            kept += remove_listed(folder, manifest)
        for name in (MANIFEST, LOCK):
            path = folder / name
            if os.path.lexists(path) and stat.S_ISREG(os.lstat(path).st_mode):
                os.unlink(path)
        kept += clear_store(folder / STORE)
        if os.path.lexists(folder / MARKER):
            os.unlink(folder / MARKER)
        left = sorted(os.listdir(folder))
        if left:
            return kept or left
        os.rmdir(folder)
    except OSError as exc:
        kept.append(f"({exc.strerror or exc})")
    return kept


# --- locks and the exchange ------------------------------------------------------------------


def not_a_lock(p: Path) -> str:
    return (
        f"--out {p}: {LOCK} is not a regular file (a FIFO, a link, a folder or a device), so "
        "not crnsim's lock; remove it"
    )


def exchange(a: Path, b: Path) -> None:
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


def lock_folder(path: Path) -> int:
    """An exclusive flock on ``path/.lock``; ConfigError if another process holds it, or if
    ``.lock`` is not a regular file (opened without following a link or blocking)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY
    while True:
        try:
            fd = os.open(path / LOCK, flags, 0o666)
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
                raise ConfigError(not_a_lock(path)) from None
            raise
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise ConfigError(not_a_lock(path))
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
