"""The perceived pose stream: frames perceived inline (simulated time) or on a worker thread (the wall clock)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from impedance_diffusion.assets import data_file
from impedance_diffusion.backends.base import WallClockPaced
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.tracker import PerceivedPoseStream, PerceivedWorldTracker
from impedance_diffusion.semantics.world import ClassNameResolver, perceive_world
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario

ARENA = Arena(3.5, 3.5, 1.0)
CAMERA = OrthoTopCamera(3.5, 3.5, 256, 256)
#: How long one frame takes to arrive and be perceived in these tests (a slow camera or a loaded machine).
SLOW_FRAME_S = 0.3
WALKER_SPEED_M_S = 0.5


@pytest.fixture(scope="module")
def reader() -> EmbeddedReader:
    return EmbeddedReader.from_pretrained()


def _walker_scene() -> Scenario:
    walker = Obstacle(
        "walker", "human", 1.0, 1.75, radius_m=0.25, height_m=1.75,
        motion=Motion(((3.2, 1.75),), WALKER_SPEED_M_S, loop=False),
    )  # fmt: skip
    pole = Obstacle("pole", "cylinder", 2.5, 0.6, radius_m=0.1)
    return Scenario("walk", ARENA, (walker, pole), (0.4, 0.4), (3.1, 3.1))


def _stream(reader, background: bool) -> tuple[PerceivedPoseStream, int, Scenario]:
    scenario = _walker_scene()
    resolver = ClassNameResolver(default_parameter_table())
    tracker = PerceivedWorldTracker(ARENA)
    first = perceive_world(render_topview(scenario, CAMERA, t_s=0.0), CAMERA, reader, resolver, ARENA)
    world = tracker.update(first, 0.0)
    (walker,) = [i for i, o in enumerate(world.obstacles) if o.kind == "human"]

    def slow_frames(t_s: float) -> np.ndarray:
        time.sleep(SLOW_FRAME_S)
        return render_topview(scenario, CAMERA, t_s=t_s)

    stream = PerceivedPoseStream(
        world, slow_frames, CAMERA, reader, resolver, ARENA, tracker, 0.1, background=background
    )
    return stream, walker, scenario


def _fly_on_the_wall_clock(stream: PerceivedPoseStream, duration_s: float) -> tuple[list[float], float]:
    """Call ``stream`` as a 25 Hz control loop on the wall clock would; each call's duration and the end time."""
    start = time.monotonic()
    calls = []
    while (now := time.monotonic() - start) < duration_s:
        t0 = time.monotonic()
        stream(now)
        calls.append(time.monotonic() - t0)
        time.sleep(max(0.0, 0.04 - (time.monotonic() - t0)))
    return calls, now


def test_frames_perceived_in_the_background_never_hold_a_control_step_and_the_walker_is_tracked(reader):
    stream, walker, scenario = _stream(reader, background=True)
    try:
        calls, end_s = _fly_on_the_wall_clock(stream, 2.0)
        centres = stream(end_s)
    finally:
        stream.close()
    assert max(calls) < SLOW_FRAME_S, f"a control step waited {max(calls):.3f} s for a frame"
    assert len(calls) >= 30  # the loop kept (about) its 25 Hz: 50 steps in 2 s
    assert stream.frames_perceived >= 2  # one a frame's latency, not one a control step
    truth = np.array(scenario.obstacles[0].position_at(end_s))
    # the last frame is up to two latencies old (longer on a loaded machine): the track's velocity carries the
    # walker on to now, within its error times that age
    assert np.linalg.norm(centres[walker] - truth) < 0.25
    assert stream.velocities_m_s(end_s)[walker][0] == pytest.approx(WALKER_SPEED_M_S, abs=0.15)


def test_frames_perceived_inline_hold_the_step_that_finds_one_due(reader):
    """What the worker thread is for: inline, a due frame costs the control step the frame's whole latency."""
    stream, _, _ = _stream(reader, background=False)
    calls, _ = _fly_on_the_wall_clock(stream, 1.0)
    assert max(calls) >= SLOW_FRAME_S
    assert len(calls) < 10


def test_closing_the_stream_stops_its_worker_thread(reader):
    stream, _, _ = _stream(reader, background=True)
    stream(0.2)  # a frame due: the worker starts on it
    stream.close()
    stream.close()  # harmless twice
    assert not any(t.name.startswith("perception") for t in threading.enumerate())


def test_only_a_backend_on_the_real_clock_is_paced_by_the_wall_clock():
    pytest.importorskip("cflib", reason="the Crazyflie backend needs cflib (the test extra)")
    from impedance_diffusion.backends.crazyflie import CrazyflieBackend, VirtualClock, load_swarm_file

    swarm = load_swarm_file(data_file("swarm_example.yaml"))
    with CrazyflieBackend(swarm, dry_run=True) as real_time, CrazyflieBackend(
        swarm, dry_run=True, clock=VirtualClock()
    ) as virtual:
        assert isinstance(real_time, WallClockPaced) and real_time.paced_by_wall_clock
        assert not virtual.paced_by_wall_clock
