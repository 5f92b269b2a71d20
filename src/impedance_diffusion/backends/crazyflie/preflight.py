"""Checks on one connected Crazyflie before it arms, through cflib's own ``Param`` and ``Log`` (imported lazily).

* :func:`ensure_param`: write a firmware parameter (Kalman estimator, high-level commander) and wait until the
  drone reports the value back;
* :func:`reset_estimator`: ``kalman.resetEstimation`` 1 then 0, then wait until the position variances
  ``kalman.varP{X,Y,Z}`` vary by less than a threshold over a window of samples (cflib's examples' test);
* :func:`read_battery_v`: ``pm.vbat`` from a log block, refused below a minimum.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from impedance_diffusion.errors import BackendError


class PreflightError(BackendError):
    """A drone failed a check before arming (parameter, estimator, battery, position)."""


REQUIRED_PARAMS: tuple[tuple[str, int, bool], ...] = (
    ("stabilizer.estimator", 2, True),  # 2 = extended Kalman filter (needed by extpos and the variances)
    ("commander.enHighLevel", 1, False),  # absent in firmware where the high-level commander is always on
)
"""(parameter, value, required): what every drone is set to before arming."""


def _in_toc(cf: Any, name: str) -> bool:
    return cf.param.toc.get_element_by_complete_name(name) is not None


def ensure_param(
    cf: Any, name: str, value: int, label: str, *, required: bool = True, timeout_s: float = 2.0
) -> bool:
    """Set ``name`` to ``value`` and wait for the drone's echo; False when it is absent and not required.

    Raises:
        PreflightError: the parameter is missing (and required), or the drone does not report ``value``.
    """
    if not _in_toc(cf, name):
        if required:
            raise PreflightError(f"{label}: firmware parameter {name} is missing (update the firmware)")
        return False
    cf.param.set_value(name, str(value))
    deadline = time.monotonic() + timeout_s
    reported: Any = None
    while time.monotonic() < deadline:
        reported = cf.param.get_value(name)
        if reported is not None and float(reported) == float(value):
            return True
        time.sleep(0.01)
    raise PreflightError(f"{label}: parameter {name} reads {reported}, expected {value}")


@contextmanager
def log_stream(cf: Any, name: str, variables: tuple[str, ...], period_ms: int) -> Iterator[queue.Queue]:
    """A started cflib log block of float ``variables``; yields a queue of ``{variable: value}`` samples."""
    from cflib.crazyflie.log import LogConfig

    config = LogConfig(name=name, period_in_ms=period_ms)
    for variable in variables:
        config.add_variable(variable, "float")
    samples: queue.Queue = queue.Queue()
    config.data_received_cb.add_callback(lambda timestamp, data, block: samples.put(dict(data)))
    try:
        cf.log.add_config(config)
    except (KeyError, AttributeError) as exc:
        raise PreflightError(f"log block {name} refused: {exc}") from None
    config.start()
    try:
        yield samples
    finally:
        config.stop()
        config.delete()


def _next_sample(
    samples: queue.Queue, deadline: float, wake: threading.Event | None
) -> dict[str, float] | None:
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or (wake is not None and wake.is_set()):
            return None
        try:
            return samples.get(timeout=min(remaining, 0.05))
        except queue.Empty:
            continue


def wait_for_estimator(
    cf: Any,
    label: str,
    *,
    threshold: float,
    window: int,
    period_ms: int,
    timeout_s: float,
    wake: threading.Event | None = None,
) -> int:
    """Block until the Kalman position variances settle; return the number of samples it took.

    Raises:
        PreflightError: not settled within ``timeout_s``.
    """
    axes = ("kalman.varPX", "kalman.varPY", "kalman.varPZ")
    history = {axis: deque([1000.0] * window, maxlen=window) for axis in axes}
    deadline = time.monotonic() + timeout_s
    count = 0
    with log_stream(cf, "kalman_variance", axes, period_ms) as samples:
        while True:
            sample = _next_sample(samples, deadline, wake)
            if sample is None:
                raise PreflightError(
                    f"{label}: the position estimator did not converge within {timeout_s:g} s"
                )
            count += 1
            for axis in axes:
                history[axis].append(float(sample[axis]))
            if all(max(h) - min(h) < threshold for h in history.values()):
                return count


def reset_estimator(cf: Any, label: str, wake: threading.Event | None = None, **wait: Any) -> int:
    """``kalman.resetEstimation`` 1, 0.1 s, 0, then :func:`wait_for_estimator` (keyword arguments)."""
    cf.param.set_value("kalman.resetEstimation", "1")
    time.sleep(0.1)
    cf.param.set_value("kalman.resetEstimation", "0")
    return wait_for_estimator(cf, label, wake=wake, **wait)


def read_battery_v(cf: Any, label: str, min_battery_v: float, timeout_s: float = 3.0) -> float:
    """``pm.vbat`` (V) of one sample.

    Raises:
        PreflightError: no sample within ``timeout_s``, or below ``min_battery_v``.
    """
    with log_stream(cf, "battery", ("pm.vbat",), 100) as samples:
        sample = _next_sample(samples, time.monotonic() + timeout_s, None)
    if sample is None:
        raise PreflightError(f"{label}: no battery reading (pm.vbat) within {timeout_s:g} s")
    vbat = float(sample["pm.vbat"])
    if vbat < min_battery_v:
        raise PreflightError(
            f"{label}: battery at {vbat:.2f} V, below {min_battery_v:.2f} V: charge it before flying"
        )
    return vbat
