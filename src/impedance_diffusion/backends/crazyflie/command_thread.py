"""One drone's radio commands on a thread of its own, so that a call that never returns blocks only that drone.

cflib 0.1.34's ``Crazyflie.send_packet`` takes ``_send_lock`` and releases it only when the link's
``send_packet`` returns: when the link fails mid-send (the radio driver's full queue raises, or a link error
sets ``Crazyflie.link`` to None between its check and its use) the lock is never released, and every later
command to that drone waits on it forever. :class:`CommandThread` runs each drone's commands in order on its
own daemon thread; the caller waits for them with a deadline (:class:`Command.wait_s`) and treats a command
that raised or did not return in time as a lost link, so the other drones are still commanded and land.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable


class Command:
    """One call queued on a :class:`CommandThread`: whether it returned, and what it raised."""

    def __init__(self, func: Callable[[], object]) -> None:
        self._func = func
        self._done = threading.Event()
        self.submitted_s = time.monotonic()
        self.error: BaseException | None = None

    @property
    def done(self) -> bool:
        """True once the call returned or raised."""
        return self._done.is_set()

    def run(self) -> None:
        try:
            self._func()
        except Exception as exc:  # noqa: BLE001 - handed to the caller, which marks the link lost
            self.error = exc
        finally:
            self._done.set()

    def wait_s(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` seconds (>= 0) for the call; True when it returned or raised."""
        return self._done.wait(max(0.0, timeout_s))


class CommandThread:
    """A daemon thread running the :class:`Command` s submitted to it, one at a time, in order.

    Args:
        name: the thread's name (for logs and debuggers).
    """

    def __init__(self, name: str) -> None:
        self._queue: queue.SimpleQueue[Command | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, func: Callable[[], object]) -> Command:
        """Queue ``func()``; the returned :class:`Command` says when it has run."""
        command = Command(func)
        self._queue.put(command)
        return command

    def stop(self) -> None:
        """End the thread after the commands already queued (a thread blocked in a call stays blocked)."""
        self._queue.put(None)

    def _run(self) -> None:
        while (command := self._queue.get()) is not None:
            command.run()
