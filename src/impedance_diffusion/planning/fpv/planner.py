"""TwoStageFPVPlanner: the paper's Diffusion Planner 2, FPV legs chained start -> waypoint(s) -> goal.

Stage ``k``: the drone's camera at the current point, facing the goal (or, where a seen obstacle stands on the
straight line to it, along the way round it on the map of the views so far,
:mod:`~impedance_diffusion.planning.fpv.floor_map`), gives a view (from a
:class:`~impedance_diffusion.planning.fpv.views.ViewSource`); the leg's target is the goal when it is visible and
reachable in the view, else an intermediate waypoint chosen automatically
(:func:`~impedance_diffusion.planning.fpv.waypoint.choose_target`); a view with no waypoint makes the drone look
round (``look_around_deg``);
the FPV diffusion model plans the leg in the view's pixels (start blob at the bottom centre) and the leg is
back-projected to the floor. The next stage starts at the waypoint. The legs are stitched in the world frame
(:func:`~impedance_diffusion.planning.fpv.stitch.stitch_legs`), at most ``max_stages`` of them.

Validity: each leg is judged by the diffusion planner's own tests (minimum route probability, and an exact
segment-cell check against the view's occupancy estimate: non-floor pixels and floor near a visible floor
edge), with its candidate budget and A* fallback (on the view's occupancy) as configured. A plan is invalid
when a leg is invalid, a stage finds no waypoint, a leg leaves the floor, or the goal is not reached within
``max_stages``; ``failure_reason`` names the stage. ``Plan.info["stages"]`` records every stage.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from impedance_diffusion.errors import InputError
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.fpv.config import FPVPlannerConfig
from impedance_diffusion.planning.fpv.floor_map import FloorMap
from impedance_diffusion.planning.fpv.legs import LegPlannerSettings
from impedance_diffusion.planning.fpv.stitch import back_project_leg, stitch_legs
from impedance_diffusion.planning.fpv.views import ScenarioViewSource, ViewSource
from impedance_diffusion.planning.fpv.waypoint import (
    NoWaypointError,
    ViewFloor,
    choose_target,
    leg_occupancy,
    start_pixel,
    view_floor,
)
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera

MetresToPixels = Callable[[np.ndarray], np.ndarray]


def _r(values, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(values, dtype=float).ravel()]


def _turned(point: np.ndarray, facing: np.ndarray, turn_deg: float) -> np.ndarray:
    """``facing`` rotated about ``point`` by ``turn_deg`` (counter-clockwise)."""
    if turn_deg == 0.0:
        return facing
    a = math.radians(turn_deg)
    d = np.asarray(facing, dtype=float) - point
    return point + np.array(
        [math.cos(a) * d[0] - math.sin(a) * d[1], math.sin(a) * d[0] + math.cos(a) * d[1]]
    )


class TwoStageFPVPlanner(LegPlannerSettings):
    """FPV diffusion planner chained over automatically chosen waypoints (scenario-level planner).

    Args:
        leg_planner: the diffusion planner loaded from an FPV checkpoint (plans one leg on one view).
        config: stage settings (defaults when None).

    ``validity`` is the leg planner's (``--fallback astar`` sets it for every leg).
    """

    name = "fpv"

    def __init__(self, leg_planner: DiffusionPlanner, config: FPVPlannerConfig | None = None) -> None:
        self.leg_planner = leg_planner
        self.config = config if config is not None else FPVPlannerConfig()

    @property
    def image_size_px(self) -> int:
        """Side of the scenario top view ``Plan.path_px`` is given in (and that overlays are drawn on)."""
        return self.config.top_view_px

    @property
    def view_size_px(self) -> int:
        """Side of the FPV views the model plans on, pixels."""
        return self.leg_planner.image_size_px

    def camera_at(
        self, point_m: np.ndarray, goal_m: np.ndarray, altitude_m: float, yaw_offset_deg: float = 0.0
    ) -> FPVCamera:
        """The drone's FPV camera at ``point_m`` (floor metres) and ``altitude_m``, facing ``goal_m`` (turned by
        ``yaw_offset_deg``, counter-clockwise)."""
        yaw = math.atan2(goal_m[1] - point_m[1], goal_m[0] - point_m[0]) + math.radians(yaw_offset_deg)
        size = self.view_size_px
        return FPVCamera(
            (float(point_m[0]), float(point_m[1]), float(altitude_m)),
            yaw,
            self.config.pitch_down_deg,
            self.config.hfov_deg,
            size,
            size,
        )

    def plan_scenario(self, scenario: Scenario) -> Plan:
        """Plan ``scenario`` from its start to its goal on views rendered by the simulator.

        Returns:
            The plan; ``path_m`` metres, ``path_px`` in the scenario's ``top_view_px`` top-view pixels.
        """

        camera = scenario_camera(scenario, self.image_size_px)
        return self.plan_views(
            ScenarioViewSource(scenario),
            scenario.start_m,
            scenario.goal_m,
            scenario.arena.altitude_m,
            metres_to_pixels=camera.metres_to_pixels,
        )

    def plan_views(
        self,
        source: ViewSource,
        start_m: tuple[float, float],
        goal_m: tuple[float, float],
        altitude_m: float,
        *,
        metres_to_pixels: MetresToPixels | None = None,
    ) -> Plan:
        """Plan from ``start_m`` to ``goal_m`` on the views ``source`` returns (a simulator or a live camera).

        Args:
            source: where the views come from; asked once per stage, for the camera at the stage's start.
            start_m: (x, y) start on the floor, metres.
            goal_m: (x, y) goal on the floor, metres.
            altitude_m: flight altitude of the camera, metres.
            metres_to_pixels: maps (N, 2) metres to the pixels ``Plan.path_px`` is given in; None: ``path_px``
                holds the metres too.

        Returns:
            A :class:`Plan` whose ``path_m`` runs exactly from ``start_m`` to ``goal_m``; ``inference_ms`` the
            planning time of all stages (model and waypoint rule, not the rendering, in ``info["render_ms"]``).

        Raises:
            InputError: start and goal coincide, or non-finite points.
        """
        start = np.asarray(start_m, dtype=float).reshape(2)
        goal = np.asarray(goal_m, dtype=float).reshape(2)
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            raise InputError("FPV planner: start and goal must be finite (x, y) metres")
        if float(np.hypot(*(goal - start))) < 1e-6:
            raise InputError("FPV planner: start and goal are the same point")
        legs, stages, failure = [], [], None
        point, reached = start, False
        plan_ms = render_ms = 0.0
        confidence = 1.0
        floor_map = FloorMap(start, goal) if self.config.waypoint_cost == "map" else None
        for k in range(self.config.max_stages):
            facing = goal
            if floor_map is not None:
                facing = floor_map.heading_point_m(point, self.config.heading_lookahead_m)
            turns = (0.0, *self.config.look_around_deg) if floor_map is not None else (0.0,)
            for turn in turns:  # look around (map rule) while a heading shows no waypoint
                t0 = time.perf_counter()
                looking = _turned(point, facing, turn)
                camera, view, floor, offset, views_ms = self._facing_view(source, point, looking, altitude_m)
                t1 = time.perf_counter()
                render_ms += views_ms
                plan_ms += (t1 - t0) * 1000.0 - views_ms
                stage, leg, leg_failure, leg_conf = self._stage(k, camera, view, floor, goal, floor_map)
                plan_ms += (time.perf_counter() - t1) * 1000.0
                stage.update(
                    render_ms=round(views_ms, 2), yaw_offset_deg=offset, facing_m=_r(facing), turn_deg=turn
                )
                if stage["rule"] != "none":
                    break
            stages.append(stage)
            if leg is None:
                failure = f"stage {k + 1}: {leg_failure}"
                break
            legs.append(leg)
            confidence = min(confidence, leg_conf)
            if leg_failure is not None and failure is None:
                failure = f"stage {k + 1}: {leg_failure}"
            point = leg[-1]
            if stage["rule"] in ("goal", "direct"):
                reached = True
                break
        if not reached and failure is None:
            failure = f"the goal is not visible within {self.config.max_stages} stages"
        if not legs or not reached:
            legs.append(np.vstack([point, goal]))  # a straight closing segment: never flown (invalid plan)
        path_m = stitch_legs(legs, start, goal, self.config.joint_smooth_m)
        path_px = np.array(path_m) if metres_to_pixels is None else np.asarray(metres_to_pixels(path_m))
        info = {
            "num_stages": len(stages),
            "max_stages": self.config.max_stages,
            "goal_reached": reached,
            "waypoints_m": [s["target_m"] for s in stages if s["rule"] == "waypoint"],
            "stages": stages,
            "stage_ms": [s["plan_ms"] for s in stages],
            "render_ms": round(render_ms, 2),
            "min_probability": min(
                (s["min_probability"] for s in stages if s.get("min_probability") is not None), default=None
            ),
            "num_candidates_tried": sum(s.get("num_candidates_tried") or 0 for s in stages),
            "fallback": "astar" if any(s.get("fallback") for s in stages) else None,
            "view_size_px": self.view_size_px,
            "num_steps": self.sampler.num_steps,
            "num_candidates": self.sampler.num_candidates,
            "scheduler": self.sampler.scheduler,
            "seed": self.sampler.seed,
        }
        return Plan(
            path_px=path_px,
            path_m=path_m,
            planner=self.name,
            inference_ms=plan_ms,
            confidence=float(np.clip(confidence, 0.0, 1.0)),
            info=info,
            valid=failure is None,
            failure_reason=failure,
        )

    def _facing_view(self, source: ViewSource, point: np.ndarray, facing: np.ndarray, altitude_m: float):
        """``(camera, view, view floor, yaw offset deg, rendering ms)``: the first heading of ``yaw_offsets_deg``
        whose start blob lies on visible floor at least ``occupancy_inflate_m`` from any visible floor edge (else
        the first)."""
        size = self.view_size_px
        start_px = np.array([[(size - 1) / 2, size - 1.0]])
        first, views_ms = None, 0.0
        for offset in self.config.yaw_offsets_deg:
            camera = self.camera_at(point, facing, altitude_m, offset)
            t0 = time.perf_counter()
            view = source.view(camera)
            views_ms += (time.perf_counter() - t0) * 1000.0
            floor = view_floor(camera, view)
            first = first or (camera, view, floor, offset)
            u, v = int(start_px[0, 0] + 0.5), int(start_px[0, 1])
            clear = floor.floor[v, u] and floor.edge_clearance_m[v, u] >= self.config.occupancy_inflate_m
            if clear:
                return camera, view, floor, offset, views_ms
        return (*first, views_ms)

    def _stage(
        self, k: int, camera: FPVCamera, view, floor: ViewFloor, goal: np.ndarray, floor_map: FloorMap | None
    ):
        """One stage: ``(stage info, world leg or None, failure reason or None, leg confidence)``; the view is
        added to ``floor_map`` first."""
        t0 = time.perf_counter()
        here = np.asarray(camera.floor_point_below_m)
        stage: dict = {"stage": k + 1, "start_m": _r(here), "yaw_rad": round(camera.yaw_rad, 5)}
        if floor_map is not None:
            floor_map.add_view(camera, view, floor.floor)
        try:
            target = choose_target(camera, view, goal, self.config, floor, floor_map)
        except NoWaypointError as exc:
            stage.update(rule="none", target_m=None, valid=False, failure_reason=str(exc))
            stage["plan_ms"] = round((time.perf_counter() - t0) * 1000.0, 2)
            return stage, None, str(exc), 0.0
        stage.update(
            rule=target.rule, target_m=_r(target.target_m), cost_to_go_m=round(target.cost_to_go_m, 4)
        )
        if target.rule == "direct":
            stage.update(
                valid=True, failure_reason=None, plan_ms=round((time.perf_counter() - t0) * 1000.0, 2)
            )
            return stage, np.vstack([here, target.target_m]), None, 1.0
        start_px = start_pixel(camera)
        occupancy = leg_occupancy(
            camera, floor, self.config, target.target_m if target.rule == "goal" else None
        )
        leg_plan = self.leg_planner.plan(
            view.image, start_px, tuple(map(float, target.target_px)), occupancy=occupancy
        )
        stage.update(
            target_px=_r(target.target_px, 3),
            valid=leg_plan.valid,
            failure_reason=leg_plan.failure_reason,
            planner=leg_plan.planner,
            fallback=leg_plan.info.get("fallback"),
            min_probability=leg_plan.info.get("min_probability"),
            num_candidates_tried=leg_plan.info.get("num_candidates_tried"),
            model_ms=round(leg_plan.inference_ms, 2),
            path_px=_r(np.asarray(leg_plan.path_px), 3),
        )
        leg = None
        try:
            leg = back_project_leg(camera, leg_plan.path_px, target.target_m)
        except InputError as exc:
            stage.update(valid=False, failure_reason=str(exc))
        stage["plan_ms"] = round((time.perf_counter() - t0) * 1000.0, 2)
        if leg is None:
            return stage, None, stage["failure_reason"], 0.0
        return stage, leg, None if stage["valid"] else stage["failure_reason"], leg_plan.confidence
