"""Atomic file writes: a reader, or a job killed mid-write, never sees half a file. And
:func:`folder_lock`, one writer at a time for a results folder; :func:`claim_results_folder`, a
results folder's manifest, so that an evaluation never overwrites a file that it did not write."""

from __future__ import annotations

import datetime
import json
import os
import re
import socket
import sys
import threading
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from dualarm_gym.errors import CorruptFile, DualArmError, FolderInUse, StateError

# ``.<name>.<token>.tmp`` beside ``<name>``: the temporary file of a write to ``<name>`` (the token
# is random hex; tempfile.mkstemp's letters, digits and underscores are matched too)
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]+\.tmp$")


def temporary_target(filename: str) -> str | None:
    """The file name that ``filename``, a temporary file of :func:`atomic_write_bytes`, was
    written for; ``None`` if it is no such temporary file."""
    match = _TEMPORARY.match(filename)
    return None if match is None else match["name"]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file (``.<name>.<token>.tmp`` beside it)
    and ``os.replace``.

    The file is created as ``open(path, "wb")`` would create it, with mode ``0o666`` less the
    umask, so that a shared results folder stays readable to the group it is shared with.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.parent / f".{path.name}.{os.urandom(4).hex()}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:  # another writer's token: draw again
            continue
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def json_text(obj: Any) -> str:
    """``obj`` as the JSON text that :func:`atomic_write_json` writes."""
    return json.dumps(obj, indent=2, sort_keys=True) + "\n"


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json_text(obj))


try:
    import fcntl
except ImportError:  # Windows: no advisory locks here (results are still checked when read)
    fcntl = None  # type: ignore[assignment]

_HELD: dict[tuple[Path, int], int] = {}  # (folder, thread) -> nesting depth of folder_lock


@contextmanager
def folder_lock(folder: Path, name: str, what: str) -> Iterator[None]:
    """Hold ``folder`` for this process alone while the block runs, or raise :class:`FolderInUse`.

    The lock is the file ``folder / name``, locked with ``flock`` and holding the owner's pid,
    host, start time and command line, which the refusal quotes. The kernel releases the lock when
    its owner ends, however it ends, so a lock file left by a killed process is stale by
    construction and simply taken over. Nested use by the same thread is allowed.

    Args:
        folder: the folder (made if missing).
        name: the lock file's name in it.
        what: what holds the folder, for the message (``"evaluation"``).
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _unwritable(folder, what, e) from None
    held = (folder.resolve(), threading.get_ident())
    if held in _HELD or fcntl is None:
        _HELD[held] = _HELD.get(held, 0) + 1
        try:
            yield
        finally:
            _HELD[held] -= 1
            if not _HELD[held]:
                del _HELD[held]
        return
    path = folder / name
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise _unwritable(folder, what, e) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderInUse(
                f"{str(folder)!r} is in use by another {what} ({_owner(path)}); wait for it to "
                f"finish, or write to another folder"
            ) from None
        owner = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.datetime.now().isoformat(timespec="seconds"),
            "command": sys.argv,
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(owner) + "\n").encode(), 0)
        _HELD[held] = 1
        try:
            yield
        finally:
            del _HELD[held]
            os.ftruncate(fd, 0)  # no pid of a finished owner is left to mislead
    finally:
        os.close(fd)  # releases the lock


def _unwritable(folder: Path, what: str, e: OSError) -> DualArmError:
    return DualArmError(
        f"cannot write into {os.path.abspath(folder)!r} for this {what} ({e.strerror or e}): "
        "choose a folder that this user can write"
    )


def _owner(path: Path) -> str:
    try:
        owner = json.loads(path.read_text())
        command = " ".join(owner["command"])
        return f"pid {owner['pid']} on {owner['host']}, started {owner['started']}: {command}"
    except (OSError, ValueError, KeyError, TypeError):  # being written this very moment
        return f"its owner has not yet written its pid into {path}"


# -- a results folder's manifest --------------------------------------------------------------

RESULTS_MANIFEST = ".dualarm_results.json"
_SHOWN = 5  # foreign files named in a refusal


def _manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of ``folder`` (``None``: it has none)."""
    path = folder / RESULTS_MANIFEST
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise CorruptFile(f"results manifest {path} does not read ({e!r}); choose another folder") from None
    if not (
        isinstance(doc, dict)
        and isinstance(doc.get("kind"), str)
        and isinstance(doc.get("files"), list)
        and all(isinstance(f, str) for f in doc["files"])
    ):
        raise CorruptFile(f"results manifest {path} holds no kind and list of files; choose another folder")
    return doc


def _is_own(relative: str, listed: Collection[str]) -> bool:
    """One of the ``listed`` files, or a file of the evaluation's episode store
    (``episodes/<name>_s<seed>.npz``, which the evaluation checks when it reads it, and computes
    again when it is not its own)."""
    return relative in listed or re.fullmatch(r"episodes/[^/]+_s\d+\.npz", relative) is not None


def _foreign_files(folder: Path, own: set[str], machinery: Collection[str]) -> list[str]:
    """Up to ``_SHOWN + 1`` entries below ``folder`` (relative POSIX paths) that are neither
    ``own`` files, ``machinery`` files of its root (its manifest, its lock), episode files
    (:func:`_is_own`) nor temporary files of any of these: what no evaluation wrote there."""
    foreign: list[str] = []
    allowed = own | {RESULTS_MANIFEST, *machinery}

    def fail(e: OSError) -> None:
        raise DualArmError(
            f"cannot read results folder {os.path.abspath(folder)!r} ({e.strerror or e}): "
            "choose a folder that this user can read and write"
        )

    for top, dirs, names in os.walk(folder, onerror=fail):
        where = Path(top).relative_to(folder).as_posix()
        prefix = "" if where == "." else f"{where}/"
        links = [d for d in dirs if os.path.islink(os.path.join(top, d))]  # not walked, not ours
        dirs[:] = sorted(d for d in dirs if d not in links)
        for name in sorted(names) + links:
            target = temporary_target(name)
            if _is_own(prefix + name, allowed) or (target is not None and _is_own(prefix + target, allowed)):
                continue
            foreign.append(prefix + name)
            if len(foreign) > _SHOWN:
                return foreign
    return foreign


def check_results_folder(folder: Path, kind: str, machinery: Collection[str] = ()) -> list[str]:
    """The files an evaluation of ``kind`` has written into ``folder`` (none: it is new or
    empty), or :class:`~dualarm_gym.errors.StateError` if an evaluation of ``kind`` may not
    write there: ``folder`` holds files that no evaluation of its kind wrote (a training run, a
    user's own files, another kind of evaluation). Reads only: nothing is made or changed.

    ``folder`` records the files in its manifest (:data:`RESULTS_MANIFEST`, with the kind).
    Beside them, it may hold its ``machinery`` files (the lock), the temporary files of killed
    writes to any of these, and episode files (``episodes/<name>_s<seed>.npz``, which the
    evaluation checks when it reads them, and computes again when they are not its own).
    """
    folder = Path(folder)
    if not folder.is_dir():
        if folder.exists() or folder.is_symlink():
            raise DualArmError(f"results folder {os.path.abspath(folder)!r} is not a folder; choose another")
        return []
    doc = _manifest(folder)
    where = os.path.abspath(folder)
    advice = (
        "an evaluation writes only into an empty or new folder, or into one of its own kind to "
        "resume it, so that it overwrites nothing it did not write: choose an empty or new folder"
    )
    if doc is not None and doc["kind"] != kind:
        raise StateError(
            f"{where!r} holds the results of an evaluation of kind {doc['kind']!r} (its "
            f"{RESULTS_MANIFEST}), not of kind {kind!r}; {advice}"
        )
    own = set() if doc is None else set(doc["files"])
    foreign = _foreign_files(folder, own, machinery)
    if foreign:
        shown = ", ".join(foreign[:_SHOWN]) + (", ..." if len(foreign) > _SHOWN else "")
        older = (
            f" (a results folder of a dualarm_gym that wrote no {RESULTS_MANIFEST} holds episodes "
            "that this code computes again anyway: delete it, or keep it and choose another folder)"
            if doc is None and any((folder / m).exists() for m in machinery)
            else ""
        )
        raise StateError(
            f"{where!r} holds files that no evaluation of kind {kind!r} wrote there ({shown}){older}; "
            f"{advice}"
        )
    return sorted(own)


def claim_results_folder(
    folder: Path, kind: str, names: Collection[str] = (), machinery: Collection[str] = ()
) -> None:
    """Check ``folder`` as :func:`check_results_folder` does, then record ``names`` (relative
    POSIX paths), the files that an evaluation of ``kind`` is about to write, in its manifest.

    The manifest is written, atomically, before the files: a job killed between the two leaves
    a listed file missing (written on the next run), never an unlisted one. The caller holds the
    folder (:func:`folder_lock`).
    """
    folder = Path(folder)
    own = check_results_folder(folder, kind, machinery)
    listed = set(own) | {str(n) for n in names}
    if (folder / RESULTS_MANIFEST).is_file() and listed == set(own):
        return
    atomic_write_json(folder / RESULTS_MANIFEST, {"kind": kind, "files": sorted(listed)})


def remove_stale_temporaries(folder: Path, machinery: Collection[str] = ()) -> list[Path]:
    """Remove, and return, the temporary files (:func:`atomic_write_bytes`) of the writes to the
    files of ``folder``'s manifest, and to its ``machinery`` files, that a killed process never
    finished: in the folder's root and in every folder below it. The caller holds ``folder``
    (:func:`folder_lock`), so none of them is being written."""
    folder = Path(folder)
    doc = _manifest(folder)
    own = {RESULTS_MANIFEST, *machinery, *([] if doc is None else doc["files"])}
    removed = []
    for top, _, names in os.walk(folder):
        where = Path(top).relative_to(folder).as_posix()
        prefix = "" if where == "." else f"{where}/"
        for name in names:
            target = temporary_target(name)
            if target is not None and _is_own(prefix + target, own):
                (Path(top) / name).unlink(missing_ok=True)
                removed.append(Path(top) / name)
    return removed
