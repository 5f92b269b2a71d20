"""The backend clock: real (monotonic) time for flights, a virtual clock for instant dry runs and tests."""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Seconds since the clock's start, and sleeping until a given time on it."""

    def now_s(self) -> float: ...

    def sleep_until(self, t_s: float, wake: threading.Event | None = None) -> None:
        """Return at ``t_s`` (at once if it is past), or as soon as ``wake`` is set."""


class MonotonicClock:
    """Real time from :func:`time.monotonic`, zero at construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float, wake: threading.Event | None = None) -> None:
        while True:
            remaining = t_s - self.now_s()
            if remaining <= 0:
                return
            if wake is None:
                time.sleep(remaining)
            elif wake.wait(remaining):
                return


class VirtualClock:
    """A clock that only moves when slept on: ``sleep_until(t)`` jumps to ``t`` at once."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._t_s = float(start_s)

    def now_s(self) -> float:
        return self._t_s

    def sleep_until(self, t_s: float, wake: threading.Event | None = None) -> None:
        if wake is not None and wake.is_set():
            return
        self._t_s = max(self._t_s, float(t_s))
