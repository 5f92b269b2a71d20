"""Perceive -> retrieve -> plan -> fly: the one function the CLI and the demo call.

A mission takes a scenario (the arena as the tracking system knows it: obstacles, start, goal, swarm), renders
or receives its top-view image, identifies the obstacles and retrieves their impedance parameters (the VLM-RAG
step), plans the global path (diffusion on the image, or the A* policy), and flies it on a backend (the
embedded simulator by default). Every collaborator is typed by its protocol and may be injected; whatever is
not injected is built from :class:`MissionConfig`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.errors import ConfigError, field_error
from impedance_diffusion.flight.loop import FlightConfig, FlightResult, fly
from impedance_diffusion.planning.base import Plan, Planner
from impedance_diffusion.planning.scenario_planning import (
    PLANNER_NAMES,
    make_planner,
    plan_on_scenario,
    scenario_camera,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.validation import check_choice, check_int
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Scenario

if TYPE_CHECKING:
    from impedance_diffusion.backends.base import Backend
    from impedance_diffusion.perception.base import SceneReader
    from impedance_diffusion.planning.diffusion.config import SamplerConfig
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.perceive import Perception

logger = logging.getLogger(__name__)

#: Side of the square top view the scene reader is given, pixels (the embedded detector's training size).
DEFAULT_PERCEPTION_IMAGE_PX = 128


@dataclass(frozen=True)
class MissionConfig:
    """Settings of one mission.

    Attributes:
        planner: ``"diffusion"`` (the shipped top-view planner) or ``"astar"`` (the A* policy).
        semantics: ``"perceive"`` (image -> reader -> retrieval -> association) or ``"table"`` (each obstacle's
            true class looked up in the database, e.g. from motion-capture names).
        reader: scene reader name for ``"perceive"`` (``default`` = the embedded detector).
        flight: flight settings.
        checkpoint: diffusion checkpoint folder; None = the shipped one. Diffusion only.
        sampler: diffusion sampler settings; None = the checkpoint's defaults. Diffusion only.
        perception_image_px: side of the square top view rendered for the scene reader, pixels.
    """

    planner: str = "diffusion"
    semantics: str = "perceive"
    reader: str = "default"
    flight: FlightConfig = FlightConfig()
    checkpoint: Path | None = None
    sampler: SamplerConfig | None = None
    perception_image_px: int = DEFAULT_PERCEPTION_IMAGE_PX

    def __post_init__(self) -> None:
        src = "mission"
        check_choice(src, "planner", self.planner, PLANNER_NAMES)
        check_choice(src, "semantics", self.semantics, ("perceive", "table"))
        if not isinstance(self.flight, FlightConfig):
            raise field_error(src, "flight", self.flight, "must be a FlightConfig")
        if self.checkpoint is not None:
            if not isinstance(self.checkpoint, str | os.PathLike):
                raise field_error(src, "checkpoint", self.checkpoint, "must be a folder path or None")
            object.__setattr__(self, "checkpoint", Path(self.checkpoint))
        if self.sampler is not None:
            from impedance_diffusion.planning.diffusion.config import SamplerConfig

            if not isinstance(self.sampler, SamplerConfig):
                raise field_error(src, "sampler", self.sampler, "must be a SamplerConfig or None")
        if self.planner != "diffusion" and (self.checkpoint is not None or self.sampler is not None):
            raise field_error(
                src, "planner", self.planner, "checkpoint and sampler apply only to the diffusion planner"
            )
        check_int(src, "perception_image_px", self.perception_image_px, 8)


@dataclass(frozen=True)
class MissionResult:
    """Outcome of :func:`run_mission`.

    Attributes:
        plan: the global plan that was flown (``path_m`` (M, 2) metres, with the planner's metadata).
        perception: the perception as JSON (``Perception.to_dict()``), or None with ``semantics="table"``.
        flight: the flight's outcome, metrics and log.
    """

    plan: Plan
    perception: dict | None
    flight: FlightResult

    @property
    def plan_path_m(self) -> np.ndarray:
        """(M, 2) global path flown, metres."""
        return self.plan.path_m


def perceive_scenario(
    scenario: Scenario,
    reader: SceneReader | None = None,
    retriever: Retriever | None = None,
    image_px: int = DEFAULT_PERCEPTION_IMAGE_PX,
) -> Perception:
    """Render the scenario's top view, run the reader and the retrieval, associate to its obstacles.

    Args:
        scenario: the arena with its tracked obstacles.
        reader: scene reader; the embedded detector when None.
        retriever: parameter retriever; the packaged database when None.
        image_px: side of the square top view given to the reader, pixels.
    """
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.perceive import perceive

    if reader is None:
        from impedance_diffusion.perception.readers import make_reader

        reader = make_reader("default")
    camera = scenario_camera(scenario, image_px)
    image = render_topview(scenario, camera)
    return perceive(image, reader, retriever or Retriever(), camera.pixels_to_metres, scenario.obstacles)


def run_mission(
    scenario: Scenario,
    config: MissionConfig = MissionConfig(),
    *,
    planner: Planner | None = None,
    reader: SceneReader | None = None,
    retriever: Retriever | None = None,
    backend: Backend | None = None,
    out_dir: str | Path | None = None,
    rng: np.random.Generator | None = None,
) -> MissionResult:
    """Perceive, plan and fly ``scenario``; with ``out_dir`` write the flight files plus ``mission.json``.

    Args:
        scenario: the mission's arena, obstacles, start, goal and swarm.
        config: mission settings; they build every collaborator that is not injected.
        planner: global planner; ``make_planner(config.planner, config.checkpoint, config.sampler)`` when None.
        reader: scene reader for ``semantics="perceive"``; ``make_reader(config.reader)`` when None.
        retriever: parameter retriever for ``semantics="perceive"``; the packaged database when None.
        backend: what flies the drones; the embedded simulator when None.
        out_dir: output folder; nothing is written when None.
        rng: generator for the start jitter and the simulator's noise.

    Raises:
        ConfigError: a reader or retriever injected into a ``semantics="table"`` mission.
    """
    # build the planner first: a bad checkpoint fails before the (slower) perception runs
    planner = (
        planner if planner is not None else make_planner(config.planner, config.checkpoint, config.sampler)
    )
    perception_dict = None
    if config.semantics == "perceive":
        if reader is None:
            from impedance_diffusion.perception.readers import make_reader

            reader = make_reader(config.reader)
        perception = perceive_scenario(scenario, reader, retriever, config.perception_image_px)
        parameters = perception.parameters
        perception_dict = perception.to_dict()
        logger.info(
            "perceived: %s", ", ".join(f"{a.obstacle_name}={a.class_name}" for a in perception.assignments)
        )
    else:
        if reader is not None or retriever is not None:
            raise ConfigError(
                "mission: field 'semantics' = 'table': a reader or retriever was given but unused"
            )
        parameters = default_parameter_table()
    plan = plan_on_scenario(planner, scenario)
    result = fly(scenario, plan.path_m, parameters, config.flight, out_dir, rng, backend)
    if out_dir is not None:
        write_json_atomic(
            Path(out_dir) / "mission.json",
            {
                "scenario": scenario.name,
                "planner": plan.planner,
                "semantics": config.semantics,
                "perception": perception_dict,
                "plan_waypoints": len(plan.path_m),
                "plan_inference_ms": plan.inference_ms,
                "success": result.success,
                "failure_reason": result.failure_reason,
                "time_to_goal_s": result.time_to_goal_s,
            },
        )
    return MissionResult(plan, perception_dict, result)
