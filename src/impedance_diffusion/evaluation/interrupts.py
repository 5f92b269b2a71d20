"""Long evaluation loops stopped by Ctrl-C or SIGTERM keep what they finished.

A loop catches ``KeyboardInterrupt``, writes (or returns) the result of the work done so far marked
``"interrupted": true``, and raises :class:`Interrupted` carrying it; the CLI exits 130.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class Interrupted(KeyboardInterrupt):
    """A job stopped by Ctrl-C or SIGTERM.

    Attributes:
        partial: the result of the work finished before the interrupt (marked ``"interrupted": True``).
    """

    def __init__(self, partial: dict[str, Any], message: str = "interrupted") -> None:
        super().__init__(message)
        self.partial = partial


def _raise_interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises ``KeyboardInterrupt``, as Ctrl-C does; the old handler is restored.

    Only the main thread may set signal handlers: elsewhere the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
