"""Process pools whose workers die with their parent, even when the parent is killed with SIGKILL.

Each worker asks the kernel for SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``, Linux) and runs a
watchdog thread that exits the worker once its parent process id changes (every POSIX system: an orphan is
re-parented). Workers are started with ``spawn``, so they are children of the process that made the pool.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

_PR_SET_PDEATHSIG = 1
WATCHDOG_INTERVAL_S = 0.5
"""How often a worker's watchdog checks that its parent is still there, in seconds."""


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, interval_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(interval_s)
    os._exit(1)  # the parent is gone: nobody will collect this worker's results


def die_with_parent(parent_pid: int, interval_s: float = WATCHDOG_INTERVAL_S) -> None:
    """Pool initializer: end this worker when process ``parent_pid`` (its parent) dies.

    Args:
        parent_pid: the pool owner's process id (``os.getpid()`` there).
        interval_s: watchdog period in seconds.
    """
    set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)
    threading.Thread(
        target=_watch_parent, args=(parent_pid, interval_s), daemon=True, name="parent-watchdog"
    ).start()


def orphan_safe_pool(max_workers: int) -> ProcessPoolExecutor:
    """A ``ProcessPoolExecutor`` of ``max_workers`` spawned workers that exit when this process dies."""
    return ProcessPoolExecutor(
        max_workers=max_workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=die_with_parent,
        initargs=(os.getpid(),),
    )
