"""Entries of a scenario index: resolved relative to the index file and kept inside its folder."""

from __future__ import annotations

from pathlib import Path

from impedance_diffusion.errors import ConfigError, field_message


def resolve_index_entry(
    index_path: str | Path, file: str, field: str = "file", allow_outside: bool = False
) -> Path:
    """The path an index entry ``file`` names, relative to the index's folder.

    Unless ``allow_outside``, the entry must resolve (links followed) inside the index's folder: an index
    cannot send a reader to ``../../etc/passwd`` or ``/etc/passwd``.

    Args:
        index_path: the index file.
        file: the entry as written in the index.
        field: the entry's field path, for the message (e.g. ``configurations[3].file``).
        allow_outside: accept entries outside the index's folder.

    Raises:
        ConfigError: an empty entry, a NUL character, or (without ``allow_outside``) a path outside the folder.
    """
    index_path = Path(index_path)
    if not file.strip() or "\x00" in file:
        raise ConfigError(field_message(str(index_path), field, file, "not a usable file name"))
    path = index_path.parent / file  # an absolute entry stays absolute
    if allow_outside:
        return path
    root = index_path.parent.resolve()
    if not path.resolve().is_relative_to(root):
        raise ConfigError(
            field_message(
                str(index_path),
                field,
                file,
                f"resolves outside the index's folder {root} (--allow-outside-index accepts it)",
            )
        )
    return path
