"""Evaluation cases for global planners: test-split samples, the paper's scenarios, MovingAI crops.

A case holds everything a planner and the metrics need: the image, start/goal pixels, the occupancy grid (for
A*), the pixel -> metre map, the obstacle clearance function and the A* reference path in metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt, label

from impedance_diffusion.data.sample import TopviewSampleConfig
from impedance_diffusion.data.shards import ShardReader
from impedance_diffusion.errors import InputError
from impedance_diffusion.planning.astar import astar_grid, cells_rc_to_px
from impedance_diffusion.planning.benchmarks import list_movingai_pairs, read_movingai_map
from impedance_diffusion.planning.scenario_planning import reference_plan, scenario_camera, start_goal_px
from impedance_diffusion.validation import check_int, check_optional
from impedance_diffusion.world.camera import HomographyCamera, OrthoTopCamera
from impedance_diffusion.world.render import occupancy_grid, render_topview
from impedance_diffusion.world.scenario_io import load_scenario, parse_scenario
from impedance_diffusion.yaml_io import read_scenario_index

ClearanceFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PlannerCase:
    """One planning query with its ground truth.

    Attributes:
        name: identifier (sample index, scenario file, map and crop).
        group: aggregation group (``E1``..``E8``, ``arena``, ``floorplan``, ``movingai/<map>``).
        image: (H, W, 3) uint8.
        start_px, goal_px: ``(u, v)`` pixels.
        occupancy: (H, W) bool, inflated, for A*.
        pixels_to_metres: (N, 2) pixels -> (N, 2) metres.
        goal_m: goal in metres (for data-set samples: the goal pixel's centre, the query the planner got).
        clearance_fn: signed distance to obstacles (metres).
        reference_path_m: (N, 2) A* path in metres.
        inflate_m: obstacle inflation of the collision ratio (0.10 m: drone radius plus margin; 0 for grid
            maps, whose cells are the obstacles).
    """

    name: str
    group: str
    image: np.ndarray
    start_px: tuple[float, float]
    goal_px: tuple[float, float]
    occupancy: np.ndarray
    pixels_to_metres: Callable[[np.ndarray], np.ndarray]
    goal_m: tuple[float, float]
    clearance_fn: ClearanceFn
    reference_path_m: np.ndarray
    inflate_m: float = 0.10


def cases_from_split(data_dir: str | Path, split: str = "test", n: int | None = None) -> list[PlannerCase]:
    """The first ``n`` samples of a generated split."""
    check_optional(check_int, "cases_from_split", "n", n, 1)
    reader = ShardReader(Path(data_dir) / split)
    count = len(reader) if n is None else min(n, len(reader))
    cases = []
    for i in range(count):
        item = reader[i]
        scene = reader.scene(i)
        scenario = parse_scenario(scene["scenario"], f"{data_dir}/{split}/scenes.json")
        h = np.asarray(item["camera_px_to_m"], dtype=float)
        height_px, width_px = np.asarray(item["images"]).shape[:2]
        camera = HomographyCamera(tuple(map(tuple, np.linalg.inv(h))), width_px, height_px)
        cases.append(
            PlannerCase(
                name=f"{split}/{i}",
                group=scene["scene_kind"],
                image=np.asarray(item["images"]),
                start_px=tuple(map(float, item["start_px"])),
                goal_px=tuple(map(float, item["goal_px"])),
                occupancy=np.asarray(item["occupancy"], dtype=bool),
                pixels_to_metres=camera.pixels_to_metres,
                goal_m=tuple(camera.pixels_to_metres(np.asarray(item["goal_px"], dtype=float)[None])[0]),
                clearance_fn=scenario.clearance_fn(),
                reference_path_m=np.asarray(item["paths_m"], dtype=float),
            )
        )
    return cases


def cases_from_scenarios(scenarios_dir: str | Path) -> list[PlannerCase]:
    """The scenarios listed in ``index.yaml`` (or every ``*.yaml``), grouped by their type."""
    folder = Path(scenarios_dir)
    index_path = folder / "index.yaml"
    if index_path.is_file():
        listed = [(folder / file, kind) for file, kind in read_scenario_index(index_path)]
    else:
        listed = [(p, p.stem) for p in sorted(folder.glob("*.yaml"))]
    if not listed:
        raise InputError(f"{folder}: no scenario files")
    labels = TopviewSampleConfig()  # scenario cases are planned and measured like the data set's samples
    cases = []
    for path, group in listed:
        scenario = load_scenario(path)
        camera = scenario_camera(scenario, labels.resolution_px)
        start, goal = start_goal_px(scenario, camera)
        cases.append(
            PlannerCase(
                name=path.stem,
                group=group,
                image=render_topview(scenario, camera),
                start_px=tuple(map(float, start)),
                goal_px=tuple(map(float, goal)),
                occupancy=occupancy_grid(scenario, camera, labels.inflate_m),
                pixels_to_metres=camera.pixels_to_metres,
                goal_m=scenario.goal_m,
                clearance_fn=scenario.clearance_fn(),
                reference_path_m=reference_plan(scenario, labels.resolution_px, labels.inflate_m).path_m,
            )
        )
    return cases


def _grid_clearance_fn(blocked: np.ndarray, camera: OrthoTopCamera) -> ClearanceFn:
    """Signed clearance in metres of a cell grid: distance to the nearest blocked cell edge (approximate)."""
    cell_m = camera.metres_per_pixel[0]
    outside = distance_transform_edt(~blocked) * cell_m - 0.5 * cell_m
    inside = -(distance_transform_edt(blocked) * cell_m - 0.5 * cell_m)
    field = np.where(blocked, inside, outside)

    def clearance(points_m: np.ndarray) -> np.ndarray:
        uv = np.rint(camera.metres_to_pixels(points_m)).astype(int)
        u = np.clip(uv[:, 0], 0, blocked.shape[1] - 1)
        v = np.clip(uv[:, 1], 0, blocked.shape[0] - 1)
        return field[v, u]

    return clearance


def render_grid(blocked: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A top-view style rendering of a cell grid: light floor, dark walls, slight blur and noise."""
    from scipy.ndimage import gaussian_filter

    floor = np.array([232.0, 230.0, 224.0]) + rng.uniform(-8, 8, size=3)
    wall = np.array([80.0, 78.0, 84.0]) + rng.uniform(-10, 10, size=3)
    image = np.where(blocked[:, :, None], wall, floor)
    image = gaussian_filter(image, sigma=(0.4, 0.4, 0)) + rng.normal(0, 2.0, size=image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def cases_from_movingai(
    benchmarks_dir: str | Path,
    crops_per_map: int = 10,
    seed: int = 0,
    cell_m: float = 0.1,
    min_cells: int = 24,
    crop_px: int | None = None,
) -> list[PlannerCase]:
    """Square crops of the MovingAI maps with random start/goal pairs in one free region (never trained on).

    ``crop_px`` is the crop side in cells (one cell per pixel); None = the data set's image size.
    """
    size = TopviewSampleConfig().resolution_px if crop_px is None else crop_px
    rng = np.random.default_rng(seed)
    cases = []
    for map_path, _ in list_movingai_pairs(Path(benchmarks_dir) / "movingai"):
        grid = read_movingai_map(map_path).occupied
        made, tries = 0, 0
        while made < crops_per_map and tries < 200 * crops_per_map:
            tries += 1
            r0 = int(rng.integers(0, grid.shape[0] - size))
            c0 = int(rng.integers(0, grid.shape[1] - size))
            blocked = grid[r0 : r0 + size, c0 : c0 + size].astype(bool)
            labels, count = label(~blocked)
            if count == 0:
                continue
            sizes = np.bincount(labels.ravel())[1:]
            cells = np.argwhere(labels == 1 + int(np.argmax(sizes)))
            if len(cells) < 200:
                continue
            a, b = cells[rng.integers(len(cells))], cells[rng.integers(len(cells))]
            if np.abs(a - b).max() < min_cells:
                continue
            path = astar_grid(blocked, tuple(a), tuple(b))
            if path is None:
                continue
            camera = OrthoTopCamera(size * cell_m, size * cell_m, size, size)
            start_px, goal_px = cells_rc_to_px(np.array([a, b]))
            cases.append(
                PlannerCase(
                    name=f"{map_path.stem}@{r0},{c0}",
                    group=f"movingai/{map_path.parent.name}",
                    image=render_grid(blocked, rng),
                    start_px=tuple(start_px),
                    goal_px=tuple(goal_px),
                    occupancy=blocked,
                    pixels_to_metres=camera.pixels_to_metres,
                    goal_m=tuple(camera.pixels_to_metres(goal_px[None])[0]),
                    clearance_fn=_grid_clearance_fn(blocked, camera),
                    reference_path_m=camera.pixels_to_metres(cells_rc_to_px(path.cells_rc)),
                    inflate_m=0.0,
                )
            )
            made += 1
    return cases
