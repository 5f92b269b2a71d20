"""Signals while the swarm flies: SIGINT, SIGTERM and SIGHUP land the swarm instead of killing the process.

A handler only records the signal and wakes the backend's sleep; the backend raises at its next safe point
(the start of ``send_setpoints``, ``read_poses`` or ``advance``, within one control period), never inside cflib
while it holds its send lock. SIGINT raises ``KeyboardInterrupt`` as Ctrl-C always did; SIGTERM and SIGHUP
raise :class:`FlightInterruptedError`. Either reaches :func:`~impedance_diffusion.backends.base.safe_flight`,
which lands. Signals that arrive while landing are logged and ignored. The previous handlers are restored
after the landing.
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

from impedance_diffusion.errors import BackendError

logger = logging.getLogger(__name__)

HANDLED_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class FlightInterruptedError(BackendError):
    """SIGTERM or SIGHUP arrived during a flight; the swarm was landed."""

    def __init__(self, signal_name: str) -> None:
        super().__init__(f"{signal_name} received during the flight: the swarm was landed")
        self.signal_name = signal_name


class FlightSignals:
    """Installs the handlers while flying; :meth:`check` raises the recorded signal at a safe point."""

    def __init__(self) -> None:
        self.wake = threading.Event()
        self.pending: str | None = None
        self.landing = False
        self._previous: dict[int, Any] = {}

    @property
    def installed(self) -> bool:
        return bool(self._previous)

    def install(self) -> None:
        """Take over the signals (main thread only; elsewhere they keep their handlers, with a warning)."""
        if self._previous:
            return
        if threading.current_thread() is not threading.main_thread():
            logger.warning("not on the main thread: SIGTERM/SIGHUP will not land the swarm")
            return
        for name in HANDLED_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None:
                self._previous[number] = signal.signal(number, self._handle)

    def restore(self) -> None:
        """Put the previous handlers back."""
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous = {}

    def _handle(self, number: int, frame: object) -> None:
        name = signal.Signals(number).name
        if self.landing or self.pending is not None:
            logger.warning("%s received while landing: ignored", name)
            return
        logger.warning("%s received: landing the swarm", name)
        self.pending = name
        self.wake.set()

    def check(self) -> None:
        """Raise the recorded signal once (KeyboardInterrupt for SIGINT, else FlightInterruptedError)."""
        if self.pending is None or self.landing:
            return
        name = self.pending
        if name == "SIGINT":
            raise KeyboardInterrupt
        raise FlightInterruptedError(name)
