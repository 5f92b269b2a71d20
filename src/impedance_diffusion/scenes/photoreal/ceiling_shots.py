"""A given scenario as a fixed ceiling camera photographs it: the scene and the same camera's empty arena.

:func:`render_photoreal` draws a new camera for every training frame; an operator's camera is fixed. This module
renders one scenario through one chosen lens (:func:`straight_down_pinhole` builds the documented
``pinhole:HEIGHT,FOV`` one) with a drawn floor, light and sensor, twice: with its obstacles (``scene``) and
without them (``empty``: the floor and its distractors only, the reference ``--background`` takes). Both shots
share everything but the obstacles and the sensor's noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.scenes.photoreal.lens import LensCamera
from impedance_diffusion.scenes.photoreal.look import draw_floors, draw_lighting, draw_sensor
from impedance_diffusion.scenes.photoreal.meshes import Mesh
from impedance_diffusion.scenes.photoreal.render import PhotorealConfig, render_world
from impedance_diffusion.scenes.photoreal.sensor import develop
from impedance_diffusion.scenes.photoreal.world import PhotorealWorld, build_world
from impedance_diffusion.world.cameras import CalibratedCamera, PinholeCeilingCamera
from impedance_diffusion.world.cameras.calibrated import look_down_rotation
from impedance_diffusion.world.scenario import Scenario


@dataclass(frozen=True)
class CeilingShots:
    """Two 8-bit frames (H, W, 3) of one fixed camera: the scenario, and the empty arena."""

    scene: np.ndarray
    empty: np.ndarray
    camera: LensCamera
    look: dict


def straight_down_pinhole(ceiling: PinholeCeilingCamera) -> CalibratedCamera:
    """The distortion-free :class:`CalibratedCamera` equal to ``ceiling`` (what ``pinhole:H,FOV`` reads)."""
    focal_px = ceiling.focal_px
    cx, cy = ceiling.principal_point_px
    return CalibratedCamera(
        fx=focal_px,
        fy=focal_px,
        cx=cx,
        cy=cy,
        width_px=ceiling.width_px,
        height_px=ceiling.height_px,
        rotation=tuple(map(tuple, look_down_rotation(ceiling.yaw_deg))),
        position_m=(ceiling.centre_m[0], ceiling.centre_m[1], ceiling.height_m),
    )


def _floor_only(world: PhotorealWorld) -> PhotorealWorld:
    """``world`` without its obstacles (mesh ids >= 1): the floor and its distractors, meshes unchanged."""
    v = world.mesh.vertices
    keep = np.repeat(v[0::3, 11] < 0.5, 3)  # one id per triangle: its first vertex's
    return PhotorealWorld(replace(world.scenario, obstacles=()), world.distractors, Mesh(v[keep]))


def render_ceiling_shots(
    scenario: Scenario,
    camera: LensCamera,
    seed: int,
    config: PhotorealConfig | None = None,
    clutter: bool = False,
) -> CeilingShots:
    """The scenario and its empty arena through ``camera``; the look (floor, light, sensor) drawn from ``seed``.

    Args:
        scenario: the obstacles to render (at their ``t = 0`` positions).
        camera: the fixed lens; its image size is the frames'.
        seed: draws the distractors, the floor, the light and the sensor; the same seed gives the same bytes.
        config: render settings (its world's distractor ranges and look ranges); None = the defaults.
        clutter: add the config's ``unknown`` clutter (desks, boxes) to the scene, which the scenario does not
            list; off by default so that the scenario stays the whole truth.
    """
    config = config or PhotorealConfig()
    world_config = config.world if clutter else replace(config.world, clutter=(0, 0))
    rng = np.random.default_rng(seed)
    world = build_world(rng, world_config, scenario)
    arena_m = (scenario.arena.width_m, scenario.arena.height_m)
    floors, floor_names = draw_floors(rng, config.look)
    lighting, kelvin = draw_lighting(rng, config.look, arena_m, camera.position_m[2] + 0.3, floors)
    sensor = draw_sensor(rng, config.look)
    frames = []
    for k, shown in enumerate((world, _floor_only(world))):
        radiance, _ = render_world(shown, camera, lighting, config.supersample)
        frames.append(develop(radiance, sensor, np.random.default_rng([seed, k]))[0])
    look = {"floors": list(floor_names), "light_kelvin": kelvin, "sensor": sensor.to_dict()}
    return CeilingShots(frames[0], frames[1], camera, look)
