"""Stable seeds: per-query random streams that do not depend on batch composition or on the process."""

from __future__ import annotations

import hashlib

import numpy as np


def stable_seed(*parts: object) -> int:
    """A 63-bit seed from ``parts`` (ints, floats, strings, bytes, numpy arrays), stable across runs and
    platforms (BLAKE2b over a canonical encoding; Python's ``hash()`` is salted per process)."""
    digest = hashlib.blake2b(digest_size=8)
    for part in parts:
        if isinstance(part, np.ndarray):
            arr = np.ascontiguousarray(part)
            blob = f"nd{arr.dtype.str}{arr.shape}".encode() + arr.tobytes()
        elif isinstance(part, bytes):
            blob = b"b" + part
        elif isinstance(part, bool | int | np.integer):
            blob = f"i{int(part)}".encode()
        elif isinstance(part, float | np.floating):
            blob = f"f{float(part).hex()}".encode()
        else:
            blob = f"s{part}".encode()
        digest.update(len(blob).to_bytes(8, "little") + blob)
    return int.from_bytes(digest.digest(), "little") & ((1 << 63) - 1)
