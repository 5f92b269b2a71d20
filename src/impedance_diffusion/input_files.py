"""Opening input files: regular files only, never blocking, every read bounded in size.

Every file the package reads on a user's behalf (images, scenarios, camera files, swarm files, databases,
path CSVs, benchmark maps) is opened here. A FIFO, a socket or a character device (``/dev/zero``,
``/dev/stdin``, a terminal) is refused with one line instead of blocking or reading without end: the path is
checked with ``stat`` (which never blocks), opened with ``O_NONBLOCK`` (so a file swapped for a FIFO after the
check cannot block the open either) and checked again on the open descriptor. A read takes at most
``max_bytes + 1`` bytes, so a file larger than its limit fails at once.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

from impedance_diffusion.errors import ImpedanceDiffusionError, InputError

__all__ = ["MAX_TEXT_FILE_BYTES", "decode_text", "open_regular_file", "read_bytes_bounded", "read_text_file"]

MAX_TEXT_FILE_BYTES = 16 << 20
"""Largest text input (a path CSV) read by :func:`read_text_file` by default, bytes (16 MiB)."""

ErrorType = type[ImpedanceDiffusionError]


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "is a directory"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a regular file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a regular file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a regular file"
    return "is not a regular file"


def open_regular_file(path: str | os.PathLike, what: str = "file", *, error: ErrorType = InputError) -> BinaryIO:
    """Open ``path`` for binary reading when it is a regular file (links are followed).

    Args:
        path: the file.
        what: what the file is, for messages (e.g. ``"scenario file"``).
        error: the error class raised.

    Returns:
        The open file (the caller closes it).

    Raises:
        ``error``: one line naming the file: missing, a directory, a FIFO, socket or device, unreadable.
    """
    source = os.fspath(path)
    try:
        mode = os.stat(source).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"{source}: cannot read {what}: {_kind(mode)}")
        fd = os.open(source, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{source}: cannot read {what}: file not found") from None
    except ValueError:  # os.stat refuses a path with a NUL byte in it
        raise error(f"{source!r}: cannot read {what}: a path cannot hold a NUL byte") from None
    except OSError as exc:
        raise error(f"{source}: cannot read {what}: {exc.strerror or type(exc).__name__}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):  # swapped between the two checks
            raise error(f"{source}: cannot read {what}: {_kind(mode)}")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)  # a regular file: ordinary reads from here on
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_bytes_bounded(
    path: str | os.PathLike, max_bytes: int, what: str = "file", *, error: ErrorType = InputError
) -> bytes:
    """The bytes of the regular file ``path``, reading at most ``max_bytes + 1``.

    Raises:
        ``error``: as :func:`open_regular_file`, or the file is larger than ``max_bytes``.
    """
    with open_regular_file(path, what, error=error) as handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"{os.fspath(path)}: cannot read {what}: {exc.strerror or type(exc).__name__}") from None
    if len(data) > max_bytes:
        raise error(f"{os.fspath(path)}: {what} larger than {max_bytes} bytes")
    return data


def decode_text(data: bytes, source: str, what: str = "file", *, error: ErrorType = InputError) -> str:
    """``data`` as UTF-8 text; a leading byte-order mark (as spreadsheet programs write) is dropped.

    Raises:
        ``error``: the bytes are not UTF-8 (naming the offset of the first bad byte).
    """
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{source}: {what} is not UTF-8 text (invalid byte at offset {exc.start})") from None


def read_text_file(
    path: str | Path,
    what: str = "file",
    *,
    max_bytes: int = MAX_TEXT_FILE_BYTES,
    error: ErrorType = InputError,
) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``max_bytes``; a byte-order mark is dropped)."""
    return decode_text(read_bytes_bounded(path, max_bytes, what, error=error), os.fspath(path), what, error=error)
