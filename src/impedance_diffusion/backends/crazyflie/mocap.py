"""Motion capture as the pose source: frames from the ``motioncapture`` package (imported lazily).

A :class:`MocapSource` yields frames of rigid-body positions in the world frame; the radio swarm forwards
each drone's position to it with cflib's ``extpos`` (the onboard Kalman filter fuses it) and uses the same
frames as the poses it reports. Tests and other systems inject their own source.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from impedance_diffusion.backends.crazyflie.swarm_file import MocapSettings
from impedance_diffusion.errors import BackendError


@runtime_checkable
class MocapSource(Protocol):
    """Frames of rigid-body positions (world frame, metres)."""

    def next_frame(self, timeout_s: float) -> dict[str, tuple[float, float, float]] | None:
        """The next frame (rigid-body name -> position), or None when none came within ``timeout_s``."""

    def close(self) -> None: ...


class MotionCaptureSource:
    """A system of the ``motioncapture`` package (Vicon, OptiTrack, Qualisys, VRPN, ...)."""

    def __init__(self, settings: MocapSettings) -> None:
        try:
            import motioncapture
        except ImportError:
            raise BackendError(
                "pose_source: mocap needs the motioncapture package: pip install motioncapture"
            ) from None
        try:
            self._mc = motioncapture.connect(settings.system, {"hostname": settings.hostname})
        except Exception as exc:  # noqa: BLE001 - the C++ library raises plain RuntimeErrors
            raise BackendError(f"cannot connect to {settings.system} at {settings.hostname}: {exc}") from None

    def next_frame(self, timeout_s: float) -> dict[str, tuple[float, float, float]] | None:
        self._mc.waitForNextFrame()  # blocks until the system sends a frame
        return {name: tuple(float(v) for v in body.position) for name, body in self._mc.rigidBodies.items()}

    def close(self) -> None:
        self._mc = None
