"""Signals while the swarm is in the air: SIGINT, SIGTERM and SIGHUP land it instead of killing the process.

:func:`~impedance_diffusion.backends.base.safe_flight` already turns SIGTERM/SIGHUP into a landing for every
backend by raising where the flight is. On the radio that could happen inside cflib while it holds its send
lock, and the landing would then never be sent. So while the swarm is in the air the Crazyflie backend
replaces those handlers (and SIGINT's): a handler only records the signal and wakes the backend's sleep, and
the backend raises at its next safe point (the start of ``send_setpoints``, ``read_poses`` or ``advance``,
within one control period). SIGINT raises ``KeyboardInterrupt`` as Ctrl-C does; SIGTERM and SIGHUP raise
:class:`~impedance_diffusion.backends.base.FlightSignalInterrupt` (a ``KeyboardInterrupt``), as
``safe_flight`` does. Either reaches ``safe_flight``, which lands. Signals that arrive while landing are logged
and ignored. The previous handlers are restored after the landing.
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

from impedance_diffusion.backends.base import FlightSignalInterrupt

logger = logging.getLogger(__name__)

HANDLED_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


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
        """Take over the signals for a new flight (main thread only; elsewhere they keep their handlers)."""
        if self._previous:
            return
        self.pending, self.landing = None, False
        self.wake.clear()
        if threading.current_thread() is not threading.main_thread():
            logger.warning("not on the main thread: signals will not land the swarm")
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
        """Raise the recorded signal (KeyboardInterrupt for SIGINT, else FlightSignalInterrupt)."""
        if self.pending is None or self.landing:
            return
        if self.pending == "SIGINT":
            raise KeyboardInterrupt
        raise FlightSignalInterrupt(self.pending)
