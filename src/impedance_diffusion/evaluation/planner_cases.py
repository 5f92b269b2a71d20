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
from impedance_diffusion.evaluation.index_paths import resolve_index_entry
from impedance_diffusion.planning.astar import astar_grid, cells_rc_to_px
from impedance_diffusion.planning.benchmarks import (
    check_scen_fits_map,
    list_movingai_maps,
    read_movingai_map,
    read_movingai_scen,
)
from impedance_diffusion.planning.metrics import DEFAULT_SPACING_M
from impedance_diffusion.planning.scenario_planning import reference_plan, scenario_camera, start_goal_px
from impedance_diffusion.planning.seeding import stable_seed
from impedance_diffusion.planning.validity import occupancy_estimates
from impedance_diffusion.validation import check_int, check_optional, check_positive
from impedance_diffusion.world.camera import HomographyCamera, OrthoTopCamera
from impedance_diffusion.world.render import occupancy_grid, render_topview
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_io import load_scenario, parse_scenario
from impedance_diffusion.yaml_io import read_scenario_index

ClearanceFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PlannerCase:
    """One planning query with its ground truth.

    Attributes:
        name: unique identifier of the case (``test/12``, a scenario file's stem, ``maze512-1-0/scen/37``).
        group: aggregation group (``E1``..``E8``, ``arena``, ``floorplan``, ``movingai/<map folder>``).
        image: (H, W, 3) uint8.
        start_px, goal_px: ``(u, v)`` pixels.
        occupancy: (H, W) bool, inflated: A*'s grid and the planner's occupancy estimate.
        pixels_to_metres: (N, 2) pixels -> (N, 2) metres.
        goal_m: goal in metres (for data-set samples: the goal pixel's centre, the query the planner got).
        clearance_fn: signed distance to obstacles (metres).
        reference_path_m: (N, 2) A* path in metres; None where the goal cannot be reached (a walled-off goal).
        inflate_m: obstacle inflation of the collision ratio (0.10 m: drone radius plus margin; 0 for grid
            maps, whose cells are the obstacles).
        obstacles: (H, W) bool, the obstacles themselves (not inflated), for the through-wall test; None: use
            ``occupancy``.
        image_id: where the image comes from (split and sample index, scenario file, map and crop origin).
        spacing_m: arc-length spacing of the collision-ratio samples, metres (a tenth of a cell on grid maps,
            so that a wall one cell thick is not stepped over).
        estimate: (H, W) bool occupancy estimate given to the planner's validity check; None: ``occupancy``
            (scenes: :func:`~impedance_diffusion.planning.validity.occupancy_estimates`, conservative at 0.10 m,
            people at their Table I separation).
        route_estimate: (H, W) bool, the estimate without the person margin the diffusion planner judges its
            model's route on (scenes with a person), or None.
        scenario: the 3-D scene, for planners that render their own views (the FPV planner); None for grids.
        metres_to_pixels: (N, 2) metres -> (N, 2) pixels, the inverse of ``pixels_to_metres`` (with
            ``scenario``).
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
    reference_path_m: np.ndarray | None
    inflate_m: float = 0.10
    obstacles: np.ndarray | None = None
    image_id: str = ""
    spacing_m: float = DEFAULT_SPACING_M
    estimate: np.ndarray | None = None
    route_estimate: np.ndarray | None = None
    scenario: Scenario | None = None
    metres_to_pixels: Callable[[np.ndarray], np.ndarray] | None = None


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
                # a walled-off goal has no A* path: no reference (no length ratio)
                reference_path_m=np.asarray(item["paths_m"], dtype=float).reshape(-1, 2)
                if len(item["paths_m"])
                else None,
                obstacles=occupancy_grid(scenario, camera, 0.0),
                **_estimates(scenario, camera),
                image_id=f"{split}/{i}",
                scenario=scenario,
                metres_to_pixels=camera.metres_to_pixels,
            )
        )
    return cases


def cases_from_scenarios(scenarios_dir: str | Path, allow_outside_index: bool = False) -> list[PlannerCase]:
    """The scenarios listed in ``index.yaml`` (or every ``*.yaml``), grouped by their type.

    Index entries are resolved relative to the index and must stay inside its folder unless
    ``allow_outside_index``.
    """
    folder = Path(scenarios_dir)
    index_path = folder / "index.yaml"
    if index_path.is_file():
        listed = [
            (resolve_index_entry(index_path, file, f"configurations[{i}].file", allow_outside_index), kind)
            for i, (file, kind) in enumerate(read_scenario_index(index_path))
        ]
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
                obstacles=occupancy_grid(scenario, camera, 0.0),
                **_estimates(scenario, camera),
                image_id=str(path),
                scenario=scenario,
                metres_to_pixels=camera.metres_to_pixels,
            )
        )
    return cases


def _estimates(scenario, camera) -> dict[str, np.ndarray | None]:
    """A scene case's ``estimate`` and ``route_estimate`` (:func:`occupancy_estimates`)."""
    estimate, route_estimate = occupancy_estimates(scenario, camera)
    return {"estimate": estimate, "route_estimate": route_estimate}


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


def _grid_case(
    blocked: np.ndarray,
    start_rc: tuple[int, int],
    goal_rc: tuple[int, int],
    name: str,
    group: str,
    image_id: str,
    cell_m: float,
    seed: int,
) -> PlannerCase | None:
    """A case on a grid crop (one cell per pixel, ``cell_m`` metres), or None when the goal is unreachable."""
    path = astar_grid(blocked, start_rc, goal_rc)
    if path is None:
        return None
    h, w = blocked.shape
    camera = OrthoTopCamera(w * cell_m, h * cell_m, w, h)
    start_px, goal_px = cells_rc_to_px(np.array([start_rc, goal_rc]))
    return PlannerCase(
        name=name,
        group=group,
        image=render_grid(
            blocked, np.random.default_rng(stable_seed(seed, image_id))
        ),  # same crop, same image
        start_px=(float(start_px[0]), float(start_px[1])),
        goal_px=(float(goal_px[0]), float(goal_px[1])),
        occupancy=blocked,
        pixels_to_metres=camera.pixels_to_metres,
        goal_m=tuple(map(float, camera.pixels_to_metres(goal_px[None])[0])),
        clearance_fn=_grid_clearance_fn(blocked, camera),
        reference_path_m=camera.pixels_to_metres(cells_rc_to_px(path.cells_rc)),
        inflate_m=0.0,
        obstacles=blocked,
        image_id=image_id,
        spacing_m=min(DEFAULT_SPACING_M, cell_m / 10.0),
    )


def _crop_around(grid_hw: tuple[int, int], a_rc, b_rc, size: int) -> tuple[int, int, int, int] | None:
    """``(r0, c0, h, w)`` of a crop of at most ``size`` cells a side holding both cells, centred on them."""
    h, w = min(size, grid_hw[0]), min(size, grid_hw[1])
    if abs(a_rc[0] - b_rc[0]) >= h or abs(a_rc[1] - b_rc[1]) >= w:
        return None
    r0 = (a_rc[0] + b_rc[0]) // 2 - h // 2
    c0 = (a_rc[1] + b_rc[1]) // 2 - w // 2
    r0 = int(np.clip(r0, max(0, max(a_rc[0], b_rc[0]) - h + 1), min(grid_hw[0] - h, min(a_rc[0], b_rc[0]))))
    c0 = int(np.clip(c0, max(0, max(a_rc[1], b_rc[1]) - w + 1), min(grid_hw[1] - w, min(a_rc[1], b_rc[1]))))
    return r0, c0, h, w


def _scen_cases(grid_map, stem, group, scen_path, pairs, size, cell_m, seed, min_cells):
    """Cases from a map's ``.scen`` rows: rows whose start and goal fit one crop and connect inside it."""
    rows = read_movingai_scen(scen_path)
    check_scen_fits_map(rows, grid_map, scen_path)
    grid = grid_map.occupied
    rng = np.random.default_rng(stable_seed(seed, stem, "scen"))
    cases = []
    for index in rng.permutation(len(rows)):
        if len(cases) >= pairs:
            break
        row = rows[int(index)]
        a, b = row.start_rc, row.goal_rc
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) < min_cells:
            continue
        crop = _crop_around(grid.shape, a, b, size)
        if crop is None:
            continue
        r0, c0, h, w = crop
        blocked = np.array(grid[r0 : r0 + h, c0 : c0 + w], dtype=bool)
        a_c, b_c = (a[0] - r0, a[1] - c0), (b[0] - r0, b[1] - c0)
        if blocked[a_c] or blocked[b_c]:
            continue
        name = f"{stem}/scen{int(index)}"
        case = _grid_case(blocked, a_c, b_c, name, group, f"{stem}.map@{r0},{c0}+{h}x{w}", cell_m, seed)
        if case is not None:
            cases.append(case)
    return cases


def _random_cases(grid, stem, group, pairs, size, cell_m, seed, min_cells):
    """Cases from random crops with random start/goal pairs in one free region (maps without ``.scen``)."""
    rng = np.random.default_rng(stable_seed(seed, stem, "random"))
    h, w = min(size, grid.shape[0]), min(size, grid.shape[1])
    min_cells = min(min_cells, max(h, w) // 2)
    cases, tries = [], 0
    while len(cases) < pairs and tries < 200 * pairs:
        tries += 1
        r0 = int(rng.integers(0, grid.shape[0] - h + 1))
        c0 = int(rng.integers(0, grid.shape[1] - w + 1))
        blocked = np.array(grid[r0 : r0 + h, c0 : c0 + w], dtype=bool)
        labels, count = label(~blocked)
        if count == 0:
            continue
        sizes = np.bincount(labels.ravel())[1:]
        cells = np.argwhere(labels == 1 + int(np.argmax(sizes)))
        if len(cells) < min(200, blocked.size // 4):
            continue
        a, b = cells[rng.integers(len(cells))], cells[rng.integers(len(cells))]
        if np.abs(a - b).max() < min_cells:
            continue
        name = f"{stem}/crop{len(cases)}"
        image_id = f"{stem}.map@{r0},{c0}+{h}x{w}"
        case = _grid_case(
            blocked, tuple(map(int, a)), tuple(map(int, b)), name, group, image_id, cell_m, seed
        )
        if case is not None:
            cases.append(case)
    return cases


def cases_from_movingai(
    benchmarks_dir: str | Path,
    pairs_per_map: int = 10,
    seed: int = 0,
    cell_m: float = 0.1,
    min_cells: int = 24,
    crop_px: int | None = None,
) -> list[PlannerCase]:
    """Crops of MovingAI maps (never trained on), one start/goal pair per case.

    A map with a ``.map.scen`` beside it gives its scenario rows (drawn in an order seeded by ``seed`` and
    the map), each in a crop centred on its start and goal, kept when both fit one crop and connect inside
    it; a map without one gives random crops with random pairs in their largest free region. Maps smaller
    than the crop are used whole. Every draw is seeded by ``(seed, map)``, so ``seed`` changes the pairs and
    a map's cases do not depend on the other maps.

    Args:
        benchmarks_dir: the benchmarks folder (its ``movingai/``) or any folder of ``.map`` files.
        pairs_per_map: cases per map (fewer when the map has fewer usable pairs).
        seed: seed of the pair and crop draws and of the rendering noise.
        cell_m: side of one grid cell, metres.
        min_cells: start and goal at least this many cells apart (Chebyshev; halved on small maps).
        crop_px: crop side in cells (one cell per pixel); None = the data set's image size (64).

    Raises:
        InputError: no ``.map`` file under the folder.
    """
    check_int("cases_from_movingai", "pairs_per_map", pairs_per_map, 1)
    check_int("cases_from_movingai", "seed", seed, 0)
    check_positive("cases_from_movingai", "cell_m", cell_m, error=InputError)
    size = TopviewSampleConfig().resolution_px if crop_px is None else check_int("", "crop_px", crop_px, 8)
    cases: list[PlannerCase] = []
    for map_path, scen_path in list_movingai_maps(benchmarks_dir):
        grid_map = read_movingai_map(map_path)
        grid = grid_map.occupied
        stem, group = map_path.stem, f"movingai/{map_path.parent.name}"
        if scen_path is not None:
            cases += _scen_cases(grid_map, stem, group, scen_path, pairs_per_map, size, cell_m, seed, min_cells)
        else:
            cases += _random_cases(grid, stem, group, pairs_per_map, size, cell_m, seed, min_cells)
    return cases
