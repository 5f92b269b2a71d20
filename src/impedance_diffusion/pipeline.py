"""Perceive -> retrieve -> plan -> fly: the one function the CLI and the demo call.

A mission takes a scenario (the arena as the tracking system knows it: obstacles, start, goal, swarm), renders
or receives its top-view image, identifies the obstacles and retrieves their impedance parameters (the VLM-RAG
step), plans the global path on the image (diffusion or A*), and flies it on a backend (the embedded simulator
by default).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.flight.loop import FlightConfig, FlightResult, fly
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Scenario

logger = logging.getLogger(__name__)

PlannerFn = Callable[[Scenario], np.ndarray]
#: Resolution of the image the embedded reader perceives.
PERCEPTION_IMAGE_PX = 128


@dataclass(frozen=True)
class MissionConfig:
    """Settings of one mission.

    Attributes:
        planner: ``"diffusion"`` (the shipped top-view planner) or ``"astar"``.
        semantics: ``"perceive"`` (image -> reader -> retrieval -> association) or ``"table"`` (each obstacle's
            true class looked up in the database, e.g. from motion-capture names).
        reader: scene reader name for ``"perceive"`` (``default`` = the embedded detector).
        flight: flight settings.
    """

    planner: str = "diffusion"
    semantics: str = "perceive"
    reader: str = "default"
    flight: FlightConfig = FlightConfig()

    def __post_init__(self) -> None:
        if self.planner not in ("diffusion", "astar"):
            raise ConfigError(f"mission: field 'planner' = {self.planner!r}: must be 'diffusion' or 'astar'")
        if self.semantics not in ("perceive", "table"):
            raise ConfigError(
                f"mission: field 'semantics' = {self.semantics!r}: must be 'perceive' or 'table'"
            )


@dataclass(frozen=True)
class MissionResult:
    """Outcome of :func:`run_mission`."""

    plan_path_m: np.ndarray
    perception: dict | None
    flight: FlightResult


def diffusion_planner_fn(planner) -> PlannerFn:
    """Scenario -> path in metres with a loaded :class:`DiffusionPlanner` on the 64x64 top view."""

    def plan(scenario: Scenario) -> np.ndarray:
        return plan_diffusion(planner, scenario).path_m

    return plan


def plan_diffusion(planner, scenario: Scenario) -> Plan:
    """Plan on the scenario's rendered 64x64 top view; the path runs exactly from start to goal (metres)."""
    camera = OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, 64, 64)
    image = render_topview(scenario, camera)
    uv = camera.metres_to_pixels(np.array([scenario.start_m, scenario.goal_m]))
    result = planner.plan(image, tuple(uv[0]), tuple(uv[1]))
    path_m = camera.pixels_to_metres(np.asarray(result.path_px, dtype=float))
    path_m[0], path_m[-1] = scenario.start_m, scenario.goal_m
    return Plan(
        result.path_px,
        path_m,
        result.planner,
        result.inference_ms,
        result.confidence,
        result.probability,
        result.info,
    )


def make_planner_fn(name: str, checkpoint: str | Path | None = None, sampler=None) -> PlannerFn:
    """The mission planner called ``name``; the diffusion planner loads ``checkpoint`` (the shipped one)."""
    if name == "astar":
        from impedance_diffusion.evaluation.campaign import astar_planner

        return astar_planner()
    from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
    from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner

    planner = DiffusionPlanner.from_pretrained(checkpoint or TOPVIEW_CHECKPOINT, sampler=sampler)
    return diffusion_planner_fn(planner)


def perceive_scenario(scenario: Scenario, reader_name: str = "default", retriever=None):
    """Render the scenario's top view, run the reader and the retrieval, associate to its obstacles."""
    from impedance_diffusion.perception.readers import make_reader
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.perceive import perceive

    camera = OrthoTopCamera(
        scenario.arena.width_m, scenario.arena.height_m, PERCEPTION_IMAGE_PX, PERCEPTION_IMAGE_PX
    )
    image = render_topview(scenario, camera)
    return perceive(
        image, make_reader(reader_name), retriever or Retriever(), camera.pixels_to_metres, scenario.obstacles
    )


def run_mission(
    scenario: Scenario,
    config: MissionConfig = MissionConfig(),
    out_dir: str | Path | None = None,
    rng: np.random.Generator | None = None,
    planner_fn: PlannerFn | None = None,
    backend=None,
) -> MissionResult:
    """Perceive, plan and fly ``scenario``; with ``out_dir`` write the flight files plus ``mission.json``."""
    perception_dict = None
    if config.semantics == "perceive":
        perception = perceive_scenario(scenario, config.reader)
        parameters = perception.parameters
        perception_dict = perception.to_dict()
        logger.info(
            "perceived: %s", ", ".join(f"{a.obstacle_name}={a.class_name}" for a in perception.assignments)
        )
    else:
        parameters = default_parameter_table()
    planner_fn = planner_fn or make_planner_fn(config.planner)
    path_m = np.asarray(planner_fn(scenario), dtype=float)
    result = fly(scenario, path_m, parameters, config.flight, out_dir, rng, backend)
    if out_dir is not None:
        write_json_atomic(
            Path(out_dir) / "mission.json",
            {
                "scenario": scenario.name,
                "planner": config.planner,
                "semantics": config.semantics,
                "perception": perception_dict,
                "plan_waypoints": len(path_m),
                "success": result.success,
                "failure_reason": result.failure_reason,
                "time_to_goal_s": result.time_to_goal_s,
            },
        )
    return MissionResult(path_m, perception_dict, result)
