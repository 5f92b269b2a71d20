"""Atomic file writes: a temporary file in the same folder, then ``os.replace``.

A reader never sees a half-written file, and a killed writer leaves at most a stray ``*.tmp`` file behind.

Files come out with the mode a plain ``open(path, "w")`` would give them (``0o666 & ~umask``: 0644 under the
usual umask 022) and folders with ``0o777 & ~umask``, not the private 0600 that :func:`tempfile.mkstemp`
leaves. The one private folder is the one made by :func:`make_private_dir` (0700, for caches).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

_UMASK_LOCK = threading.Lock()
_PROC_STATUS = Path("/proc/self/status")


def current_umask() -> int:
    """The process umask, read without changing it where the system allows.

    Linux reports it in ``/proc/self/status``; elsewhere it is read by setting a private mask (0o077) and
    restoring the old one at once, under a lock, so a file another thread creates meanwhile is only ever more
    private, never less.
    """
    try:
        for line in _PROC_STATUS.read_text(encoding="ascii").splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


def file_mode() -> int:
    """Permission bits of a new file under the current umask (``0o666 & ~umask``)."""
    return 0o666 & ~current_umask()


def dir_mode() -> int:
    """Permission bits of a new folder under the current umask (``0o777 & ~umask``)."""
    return 0o777 & ~current_umask()


def make_private_dir(path: str | Path) -> Path:
    """Create the folder ``path`` readable by its owner only (0700); parents follow the umask.

    An existing folder keeps its mode (its owner chose it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        return path
    os.chmod(path, 0o700)
    return path


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (parent folders are created); the file gets :func:`file_mode`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            os.fchmod(handle.fileno(), file_mode())
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted JSON (byte-stable for equal inputs) atomically."""
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def replace_dir_atomic(target: str | Path, write: Callable[[Path], None]) -> None:
    """Write a folder via ``write(tmp)`` and swap it in; a crash leaves the old or the new folder whole.

    The new folder gets :func:`dir_mode`. A swap cut short is undone by :func:`recover_dir`.
    """
    target = Path(target)
    tmp, old = target.with_name(f".{target.name}.tmp"), target.with_name(f".{target.name}.old")
    shutil.rmtree(tmp, ignore_errors=True)
    write(tmp)
    os.chmod(tmp, dir_mode())
    if target.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
    os.replace(tmp, target)
    shutil.rmtree(old, ignore_errors=True)


def recover_dir(target: str | Path) -> None:
    """Undo a :func:`replace_dir_atomic` cut short: restore ``.old`` if the new folder never arrived, drop ``.tmp``."""
    target = Path(target)
    old = target.with_name(f".{target.name}.old")
    shutil.rmtree(target.with_name(f".{target.name}.tmp"), ignore_errors=True)
    if not target.exists() and old.is_dir():
        os.replace(old, target)
