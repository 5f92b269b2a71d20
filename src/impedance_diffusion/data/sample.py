"""One top-view training sample: a random scene, its render, occupancy, A* path and the 3-channel target."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.planning.astar import astar_grid, cells_rc_to_px
from impedance_diffusion.planning.diffusion.masks import TRAJECTORY_CHANNEL, make_target
from impedance_diffusion.scenes.arena import ArenaSceneConfig, generate_arena_scene
from impedance_diffusion.scenes.corridors import generate_corridor_scene
from impedance_diffusion.scenes.floorplan import FloorPlanConfig, generate_floorplan_scene
from impedance_diffusion.scenes.long_walls import generate_long_wall_scene
from impedance_diffusion.scenes.map_style import render_map_style
from impedance_diffusion.scenes.mazes import generate_maze_scene
from impedance_diffusion.scenes.rooms import generate_one_door_room_scene
from impedance_diffusion.scenes.speckle import generate_speckle_scene
from impedance_diffusion.scenes.walled_off import generate_walled_off_scene
from impedance_diffusion.world.augment import AugmentConfig, jitter_camera
from impedance_diffusion.world.render import occupancy_grid, render_topview
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera

#: Bumped whenever a change to the generator changes the samples a seed produces.
GENERATOR_VERSION = 1

#: Scene kinds of a ``scene_mix`` beside ``arena`` and ``floorplan``: ``(rng, inflate_m) -> Scenario | None``.
HARD_SCENE_GENERATORS: dict[str, Callable[[np.random.Generator, float], Scenario | None]] = {
    "long_walls": lambda rng, inflate: generate_long_wall_scene(rng, inflate_m=inflate),
    "corridor": lambda rng, inflate: generate_corridor_scene(rng, inflate_m=inflate),
    "one_door_room": lambda rng, inflate: generate_one_door_room_scene(rng, inflate_m=inflate),
    "maze": lambda rng, inflate: generate_maze_scene(rng, inflate_m=inflate),
    "speckle": lambda rng, inflate: generate_speckle_scene(rng, inflate_m=inflate),
    "walled_off": lambda rng, inflate: generate_walled_off_scene(rng, inflate_m=inflate),
}
SCENE_KINDS = ("arena", "floorplan", *HARD_SCENE_GENERATORS)
#: Scene kinds whose label is "no path": the trajectory channel is empty (start and goal blobs only).
UNSOLVABLE_KINDS = ("walled_off",)
#: The mix of the next training run: half today's scenes, half the hard ones.
HARD_SCENE_MIX: tuple[tuple[str, float], ...] = (
    ("arena", 0.30),
    ("floorplan", 0.20),
    ("long_walls", 0.12),
    ("corridor", 0.10),
    ("one_door_room", 0.08),
    ("maze", 0.10),
    ("speckle", 0.06),
    ("walled_off", 0.04),
)
HARD_MAP_STYLE_FRACTION = 0.25


@dataclass(frozen=True)
class TopviewSampleConfig:
    """How samples are made.

    Attributes:
        resolution_px: image side (the model's is 64).
        floorplan_fraction: share of ProcTHOR-like floor plans; the rest are paper-style arenas.
        inflate_m: obstacles are inflated by this radius (drone radius plus margin) before A*.
        augment_fraction: share of samples rendered with photometric and perspective augmentation.
        max_tries: draws per sample before giving up (a bug, not bad luck, if ever reached).
        scene_mix: ``((kind, weight), ...)`` over :data:`SCENE_KINDS` (weights normalised); None: arenas and
            floor plans by ``floorplan_fraction`` (the mix of the shipped model's data, same samples per seed).
        map_style_fraction: share of samples rendered map-style (dark occupied cells on a light floor,
            :func:`~impedance_diffusion.scenes.map_style.render_map_style`) instead of the arena style.
    """

    resolution_px: int = 64
    floorplan_fraction: float = 0.4
    inflate_m: float = 0.10
    augment_fraction: float = 0.7
    max_tries: int = 100
    arena: ArenaSceneConfig = ArenaSceneConfig()
    floorplan: FloorPlanConfig = FloorPlanConfig()
    augment: AugmentConfig = AugmentConfig()
    scene_mix: tuple[tuple[str, float], ...] | None = None
    map_style_fraction: float = 0.0

    @classmethod
    def hard(cls) -> TopviewSampleConfig:
        """The hard mix (:data:`HARD_SCENE_MIX`, :data:`HARD_MAP_STYLE_FRACTION` map-style renders)."""
        return cls(scene_mix=HARD_SCENE_MIX, map_style_fraction=HARD_MAP_STYLE_FRACTION)

    def __post_init__(self) -> None:
        if self.resolution_px < 8:
            raise ConfigError(
                f"TopviewSampleConfig: field 'resolution_px' = {short_repr(self.resolution_px)}: must be >= 8"
            )
        if self.scene_mix is not None:
            mix = tuple((str(k), float(w)) for k, w in self.scene_mix)
            bad = [k for k, w in mix if k not in SCENE_KINDS or not w >= 0]
            if bad or not mix or sum(w for _, w in mix) <= 0:
                raise ConfigError(
                    f"TopviewSampleConfig: field 'scene_mix' = {short_repr(self.scene_mix)}: need (kind, weight >= 0) "
                    f"pairs over {', '.join(SCENE_KINDS)} with a positive total"
                )
            object.__setattr__(self, "scene_mix", mix)
        for name in ("floorplan_fraction", "augment_fraction", "map_style_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(
                    f"TopviewSampleConfig: field '{name}' = {short_repr(getattr(self, name))}: must be in [0, 1]"
                )
        if self.inflate_m < 0:
            raise ConfigError(
                f"TopviewSampleConfig: field 'inflate_m' = {short_repr(self.inflate_m)}: must be >= 0"
            )


@dataclass(frozen=True)
class TopviewSample:
    """Everything stored for one sample (shapes for resolution R, path of N cells)."""

    scenario: Scenario
    scene_kind: str  # one of SCENE_KINDS, "+map" when rendered map-style
    image: np.ndarray  # (R, R, 3) uint8
    target: np.ndarray  # (3, R, R) float32 in [0, 1]
    occupancy: np.ndarray  # (R, R) bool, inflated
    start_px: np.ndarray  # (2,) (u, v)
    goal_px: np.ndarray  # (2,)
    path_px: np.ndarray  # (N, 2)
    path_m: np.ndarray  # (N, 2)
    camera_px_to_m: np.ndarray  # (3, 3) homography pixels -> metres


def _pixel_to_metre_homography(camera) -> np.ndarray:
    """The (3, 3) homography of a planar camera, fitted on its image corners."""
    w, h = camera.width_px, camera.height_px
    px = np.array([[0.0, 0.0], [w - 1.0, 0.0], [w - 1.0, h - 1.0], [0.0, h - 1.0]])
    m = camera.pixels_to_metres(px)
    rows = []
    for (x, y), (u, v) in zip(px, m, strict=True):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    hom = vt[-1].reshape(3, 3)
    return hom / hom[2, 2]


def make_topview_sample(
    rng: np.random.Generator, config: TopviewSampleConfig = TopviewSampleConfig()
) -> TopviewSample:
    """Draw scenes until one gives a valid sample (start and goal on free cells, goal reachable)."""
    r = config.resolution_px
    for _ in range(config.max_tries):
        kind = _draw_kind(rng, config)
        if kind == "floorplan":
            scene = generate_floorplan_scene(rng, config.floorplan)
        elif kind == "arena":
            scene = generate_arena_scene(rng, config.arena)
        else:
            scene = HARD_SCENE_GENERATORS[kind](rng, config.inflate_m)
        if scene is None:
            continue
        camera = scenario_camera(scene, r)
        augmented = rng.random() < config.augment_fraction
        if augmented:
            camera = jitter_camera(camera, config.augment, rng)
        occupancy = occupancy_grid(scene, camera, config.inflate_m)
        start_px = np.rint(camera.metres_to_pixels(np.array([scene.start_m]))[0])
        goal_px = np.rint(camera.metres_to_pixels(np.array([scene.goal_m]))[0])
        cells = [(int(p[1]), int(p[0])) for p in (start_px, goal_px)]
        if any(not (0 <= c[0] < r and 0 <= c[1] < r) or occupancy[c] for c in cells) or cells[0] == cells[1]:
            continue
        grid_path = astar_grid(occupancy, cells[0], cells[1])
        unsolvable = kind in UNSOLVABLE_KINDS
        if (grid_path is None) != unsolvable:
            continue
        map_style = config.map_style_fraction > 0 and rng.random() < config.map_style_fraction
        if map_style:
            image = render_map_style(scene, camera, rng)
        else:
            image = render_topview(scene, camera, rng=rng, augment=config.augment if augmented else None)
        path_px = np.zeros((0, 2)) if unsolvable else cells_rc_to_px(grid_path.cells_rc)
        target = make_target((r, r), start_px, goal_px, path_px if len(path_px) else start_px[None])
        if unsolvable:
            target[TRAJECTORY_CHANNEL] = 0.0  # the label of "no path": start and goal blobs only
        return TopviewSample(
            scenario=scene,
            scene_kind=kind + ("+map" if map_style else ""),
            image=image,
            target=target,
            occupancy=occupancy,
            start_px=start_px,
            goal_px=goal_px,
            path_px=path_px,
            path_m=camera.pixels_to_metres(path_px),
            camera_px_to_m=_pixel_to_metre_homography(camera),
        )
    raise RuntimeError(
        f"no valid sample after {config.max_tries} draws; the scene generator settings are unusable"
    )


def _draw_kind(rng: np.random.Generator, config: TopviewSampleConfig) -> str:
    """The scene kind of the next draw (the default mix draws exactly as before ``scene_mix`` existed)."""
    if config.scene_mix is None:
        return "floorplan" if rng.random() < config.floorplan_fraction else "arena"
    kinds = [k for k, _ in config.scene_mix]
    weights = np.array([w for _, w in config.scene_mix])
    return kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
