"""Atomic file writes, shared by every part of reload that writes results.

Each writer goes to a temporary file in the target's directory, is flushed to
disk, given a normal file mode and renamed onto the target (``os.replace`` is
atomic on POSIX), so a crash never leaves a half-written checkpoint, result,
figure or video.
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def atomic_write(path: str | os.PathLike, write: Callable[[str], Any], *,
                 suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` (which creates the file's content at ``tmp_path``),
    then rename the temporary file onto ``path``. ``suffix`` is the temporary
    file's ending, for writers that pick a format from it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        # Not tempfile.mkstemp: it names its file only once the file exists, so a
        # SIGTERM or Ctrl-C raised in between (reload.cliutil.Interrupted) left a
        # temporary file that no ``finally`` knew of (seen once in the suite). Here the
        # name is bound first, and the file created inside this ``try``.
        while True:
            tmp = os.path.join(path.parent, f".{path.name}.{_random_name()}{suffix}")
            try:
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
                break
            except FileExistsError:  # another writer's name: not ours to remove
                tmp = None
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # created 0600, as mkstemp does
        os.replace(tmp, path)
    except OSError as e:
        if e.errno == errno.ENOSPC:  # name the file the full disk refused
            raise DiskFull(e.errno, f"no space left on device: '{path}' was not written "
                           "(its last whole version, if any, is kept); free space and rerun "
                           "(train and sweep: with --resume)") from None
        raise
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


_NAME_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789_"  # mkstemp's


def _random_name() -> str:
    return "".join(secrets.choice(_NAME_CHARS) for _ in range(8))


class DiskFull(OSError):
    """A write refused by a full disk (``ENOSPC``), naming the file not written."""

    def __str__(self) -> str:
        return str(self.args[1])


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (tuple, set)):
        return list(x)
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_jsonable)
                             + "\n")


# ---------------------------------------------------------------------------
# one writer per run directory
# ---------------------------------------------------------------------------
LOCK_NAME = ".reload.lock"


class RunDirBusy(OSError):
    """Another live process is writing into the same run directory."""


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read_lock(lock: Path) -> tuple[int, str]:
    try:
        text = lock.read_text()
    except OSError:
        return -1, ""
    first, _, rest = text.partition("\n")
    try:
        return int(first.strip()), rest.strip()
    except ValueError:
        return -1, text.strip()


_TEMPORARY = re.compile(r"\..+\.[a-z0-9_]{8}\.[A-Za-z0-9]+")  # atomic_write's names


def remove_stale_temporaries(directory: str | os.PathLike) -> list[Path]:
    """Remove the temporary files :func:`atomic_write` leaves behind when its process
    is killed mid-write (``.NAME.XXXXXXXX.SUFFIX``) anywhere below ``directory``; the
    files they were to replace are whole. Call only while no other writer is live
    (:class:`RunDirLock` does, when it takes over a dead owner's lock)."""
    removed = []
    for f in Path(directory).rglob(".*"):
        if f.is_file() and _TEMPORARY.fullmatch(f.name):
            try:
                f.unlink()
                removed.append(f)
            except OSError:
                pass
    return removed


class RunDirLock:
    """An exclusive lock on a run directory: the file ``DIR/.reload.lock``, created
    with ``O_CREAT | O_EXCL`` and holding the owner's pid and command, removed on
    release. A lock whose pid is no longer alive (a killed run) is stale and is
    taken over, and the temporary files of that run's interrupted writes are
    removed (:func:`remove_stale_temporaries`). A second live writer gets
    :class:`RunDirBusy` naming the directory and the other process. Re-entrant
    within one process (nested ``with``)."""

    _held: dict[str, int] = {}  # resolved lock path -> depth, this process

    def __init__(self, directory: str | os.PathLike, what: str = ""):
        self.dir = Path(directory)
        self.what = what or " ".join(sys.argv) or "python"
        self.lock = self.dir / LOCK_NAME
        self._key = ""

    def acquire(self) -> RunDirLock:
        if self.dir.exists() and not self.dir.is_dir():
            raise NotADirectoryError(f"run directory '{self.dir}' is a file, not a directory")
        self.dir.mkdir(parents=True, exist_ok=True)
        self._key = str(self.lock.resolve())
        if self._held.get(self._key):
            self._held[self._key] += 1
            return self
        for _ in range(3):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid, cmd = _read_lock(self.lock)
                if pid == os.getpid() or not _pid_alive(pid):
                    # stale (its owner died) or unreadable: take it over, and drop
                    # the temporary files of the writes its death cut short
                    try:
                        self.lock.unlink()
                    except FileNotFoundError:
                        pass
                    if pid != os.getpid():
                        remove_stale_temporaries(self.dir)
                    continue
                raise RunDirBusy(
                    f"run directory '{self.dir}' is in use by another reload process "
                    f"(pid {pid}: {cmd or '?'}); wait for it to finish or write to "
                    f"another directory (remove {self.lock} only if that process is gone)"
                ) from None
            try:
                with os.fdopen(fd, "w") as f:
                    f.write(f"{os.getpid()}\n{self.what}\n")
            except OSError as e:  # e.g. a full disk: leave no empty lock behind
                self.lock.unlink(missing_ok=True)
                if e.errno == errno.ENOSPC:
                    raise DiskFull(e.errno, f"no space left on device: cannot write the "
                                   f"lock {self.lock}; nothing was written") from None
                raise
            self._held[self._key] = 1
            return self
        raise RunDirBusy(f"run directory '{self.dir}': could not take {self.lock}")

    def release(self) -> None:
        depth = self._held.get(self._key, 0)
        if depth > 1:
            self._held[self._key] = depth - 1
            return
        self._held.pop(self._key, None)
        pid, _ = _read_lock(self.lock)
        if pid == os.getpid():
            try:
                self.lock.unlink()
            except FileNotFoundError:
                pass

    def __enter__(self) -> RunDirLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def lock_run_dir(directory: str | os.PathLike, what: str = "") -> RunDirLock:
    """``with lock_run_dir(out): ...``: hold :class:`RunDirLock` on ``out``."""
    return RunDirLock(directory, what)
