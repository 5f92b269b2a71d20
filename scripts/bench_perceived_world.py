"""Benchmark: the paper's configurations flown on the perceived world only (ceiling-camera renders).

Usage: python scripts/bench_perceived_world.py [--variants clean,photometric,tilt] [--runs 5]
       [--scenarios 'scenarios/paper/e*.yaml'] [--out runs/bench_perceived_world.json]

For every configuration and image variant:

1. the scenario is rendered at t = 0 by the 1920x1080 pinhole ceiling camera (4.4 m, 78 deg diagonal) --
   ``clean``; ``photometric``: other lighting, contrast, colour cast, brightness gradient, soft shadows, blur,
   sensor noise and a tiled floor; ``tilt``: the camera tilted by 1 deg about a random horizontal axis while
   perception keeps the nominal (untilted) camera model;
2. :func:`~impedance_diffusion.semantics.world.perceive_world` (embedded detector, Table I parameters) gives the
   perceived obstacles; the perception error of each true obstacle is the distance from its centre to the
   nearest perceived obstacle's centre, and its bounding-radius error relative to the truth;
3. the A* policy plans on the perceived scenario, and the flight's controller reads only the perceived
   obstacles (``fly(..., perceived_obstacles=...)``); where the perceived world holds humans, a pose stream
   tracks them in 4 Hz frames of the same camera at 320x180 (``PerceivedPoseStream``); the simulator keeps the
   true scenario, so success and collisions are against the truth;
4. ``clean`` also flies the scenario's ground truth (A* on the true scenario, the controller on the true
   obstacles) as the reference.

Runs use the campaign's settings: 5 runs per configuration, ``default_rng([seed, i, k])``, 3 cm start jitter,
0.5 mm pose noise, 40 s limit.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.evaluation.campaign import CampaignConfig
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.planning.scenario_planning import (
    ScenarioAStarPlanner,
    plan_on_scenario,
    replan_on_snapshot,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.tracker import PerceivedPoseStream, PerceivedWorldTracker
from impedance_diffusion.semantics.world import ClassNameResolver, PerceptionConfig, perceive_world
from impedance_diffusion.world.augment import AugmentConfig
from impedance_diffusion.world.camera import HomographyCamera, PinholeCeilingCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario

PHOTOMETRIC = AugmentConfig(
    brightness=0.25,
    contrast=0.20,
    colour_shift=10.0,
    blur_sigma_px_max=1.5,
    noise_std_max=6.0,
    shadow_prob=1.0,
    shadow_offset_m=0.06,
    shadow_strength=0.25,
    floor_texture_prob=0.5,
    perspective_px=0.0,
    gradient=0.20,
)
TILT_DEG = 1.0


def tilted(camera: PinholeCeilingCamera, tilt_deg: float, rng: np.random.Generator) -> HomographyCamera:
    """``camera`` rotated by ``tilt_deg`` about a random horizontal axis through its centre (a homography)."""
    w, h = camera.width_px, camera.height_px
    f, (cu, cv) = camera.focal_px, camera.principal_point_px
    k = np.array([[f, 0, cu], [0, f, cv], [0, 0, 1.0]])
    axis_angle = rng.uniform(0, 2 * np.pi)
    axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    a = math.radians(tilt_deg)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + math.sin(a) * cross + (1 - math.cos(a)) * cross @ cross
    warp = k @ rot @ np.linalg.inv(k)
    corners_px = np.array([[0.0, 0.0], [w - 1.0, 0.0], [w - 1.0, h - 1.0], [0.0, h - 1.0]])
    corners_m = camera.pixels_to_metres(corners_px)
    homog = np.hstack([corners_px, np.ones((4, 1))]) @ warp.T
    moved = homog[:, :2] / homog[:, 2:]
    return HomographyCamera.from_correspondences(moved, corners_m, w, h)


def perception_errors(scenario, world) -> list[dict]:
    """Per true obstacle: centre error to the nearest perceived centre, bounding-radius error, class."""
    out = []
    perceived = world.items
    for o in scenario.obstacles:
        if not perceived:
            out.append({"name": o.name, "kind": o.kind, "centre_error_m": None})
            continue
        d = [math.hypot(p.obstacle.x_m - o.x_m, p.obstacle.y_m - o.y_m) for p in perceived]
        best = perceived[int(np.argmin(d))]
        true_r = o.bounding_radius_m()
        out.append(
            {
                "name": o.name,
                "kind": o.kind,
                "perceived_class": best.class_name,
                "centre_error_m": round(min(d), 4),
                "radius_error_rel": round((best.obstacle.bounding_radius_m() - true_r) / true_r, 4),
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="scenarios/paper/e*.yaml")
    ap.add_argument("--variants", default="clean,photometric,tilt")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/bench_perceived_world.json")
    args = ap.parse_args(argv)
    files = sorted(glob.glob(args.scenarios))
    reader = EmbeddedReader.from_pretrained()
    table = default_parameter_table()
    resolver = ClassNameResolver(table)
    camera = PinholeCeilingCamera()
    stream_camera = PinholeCeilingCamera(width_px=320, height_px=180)
    planner = ScenarioAStarPlanner()
    campaign = CampaignConfig()
    cfg = FlightConfig(
        max_time_s=40.0,
        write_plots=False,
        write_animation=False,
        start_jitter_m=campaign.start_jitter_m,
    )
    cfg = replace(cfg, simulator=replace(cfg.simulator, pose_noise_m=campaign.pose_noise_m))
    pconfig = PerceptionConfig()
    report: dict = {"variants": {}, "machine": "", "date": time.strftime("%Y-%m-%d")}
    for variant in args.variants.split(","):
        rows = []
        t0 = time.time()
        for i, path in enumerate(files):
            scenario = load_scenario(path)
            img_rng = np.random.default_rng([args.seed, i, 999])
            augment = PHOTOMETRIC if variant == "photometric" else None
            render_cam = tilted(camera, TILT_DEG, img_rng) if variant == "tilt" else camera
            image = render_topview(scenario, render_cam, rng=img_rng if augment else None, augment=augment)
            tp = time.time()
            world0 = perceive_world(image, camera, reader, resolver, scenario.arena, pconfig)
            perceive_s = time.time() - tp
            errors = perception_errors(scenario, world0)
            perceived_scenario = (
                PerceivedWorldTracker(scenario.arena)
                .update(world0, 0.0)
                .to_scenario(scenario.arena, scenario.start_m, scenario.goal_m, scenario.swarm)
            )
            try:
                plan = plan_on_scenario(planner, perceived_scenario).path_m
            except ImpedanceDiffusionError as exc:  # counted as failed runs
                print(f"{variant:<12} {scenario.name:<6} planning failed: {exc}", flush=True)
                plan = None
            runs = []
            for k in range(args.runs if plan is not None else 0):
                tracker = PerceivedWorldTracker(scenario.arena)
                world = tracker.update(world0, 0.0)
                stream = None
                if any(item.class_name in tracker.config.tracked_classes for item in world.items):
                    frame_rng = np.random.default_rng([args.seed, i, k, 7])
                    stream_render = (
                        tilted(stream_camera, TILT_DEG, np.random.default_rng([args.seed, i, 999]))
                        if variant == "tilt"
                        else stream_camera
                    )

                    def frames(t_s, sc=scenario, cam=stream_render, rng=frame_rng, aug=augment):
                        return render_topview(sc, cam, t_s=t_s, rng=rng if aug else None, augment=aug)

                    stream = PerceivedPoseStream(
                        world, frames, stream_camera, reader, resolver, scenario.arena, tracker, 0.25, pconfig
                    )
                rng = np.random.default_rng([args.seed, i, k])
                result = fly(
                    scenario,
                    plan,
                    world.parameters,
                    cfg,
                    rng=rng,
                    perceived_obstacles=world.obstacles,
                    perceived_positions=stream,
                    replanner=replan_on_snapshot,
                )
                runs.append(
                    {
                        "success": result.success,
                        "failure_reason": result.failure_reason,
                        "collisions": len(result.collisions),
                        "time_to_goal_s": result.time_to_goal_s,
                    }
                )
            row = {
                "scenario": scenario.name,
                "perceived": [item.to_dict() for item in world0.items],
                "errors": errors,
                "perceive_s": round(perceive_s, 2),
                "runs": runs
                or [{"success": False, "failure_reason": "planning_failed", "collisions": 0}] * args.runs,
            }
            if variant == "clean":
                truth_plan = plan_on_scenario(planner, scenario).path_m
                truth_runs = []
                for k in range(args.runs):
                    result = fly(
                        scenario, truth_plan, table, cfg, rng=np.random.default_rng([args.seed, i, k])
                    )
                    truth_runs.append({"success": result.success, "collisions": len(result.collisions)})
                row["truth_runs"] = truth_runs
            rows.append(row)
            runs = row["runs"]
            ok = sum(r["success"] for r in runs)
            worst = max((e["centre_error_m"] or 0.0) for e in errors) if errors else 0.0
            print(
                f"{variant:<12} {scenario.name:<6} perceived {len(world0.items)}/{len(scenario.obstacles)} "
                f"max centre error {worst:.3f} m  success {ok}/{len(runs)}  "
                f"collisions {sum(r['collisions'] for r in runs)}",
                flush=True,
            )
        report["variants"][variant] = summarise(rows) | {"wall_s": round(time.time() - t0, 1), "rows": rows}
        print(json.dumps({variant: summarise(rows)}, indent=1), flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1))
    return 0


def summarise(rows: list[dict]) -> dict:
    runs = [r for row in rows for r in row["runs"]]
    errors = [e for row in rows for e in row["errors"] if e["centre_error_m"] is not None]
    centre = np.array([e["centre_error_m"] for e in errors]) if errors else np.zeros(0)
    radius = np.array([abs(e["radius_error_rel"]) for e in errors]) if errors else np.zeros(0)
    out = {
        "runs": len(runs),
        "success": sum(r["success"] for r in runs),
        "collisions": sum(r["collisions"] for r in runs),
        "failed": sorted({row["scenario"] for row in rows for r in row["runs"] if not r["success"]}),
        "obstacles": len(errors),
        "class_correct": sum(e["perceived_class"] == e["kind"] for e in errors),
        "centre_error_mean_m": round(float(centre.mean()), 4) if centre.size else None,
        "centre_error_max_m": round(float(centre.max()), 4) if centre.size else None,
        "radius_error_rel_mean": round(float(radius.mean()), 4) if radius.size else None,
        "radius_error_rel_max": round(float(radius.max()), 4) if radius.size else None,
    }
    truth = [r for row in rows for r in row.get("truth_runs", [])]
    if truth:
        out["truth_success"] = sum(r["success"] for r in truth)
        out["truth_collisions"] = sum(r["collisions"] for r in truth)
    return out


if __name__ == "__main__":
    sys.exit(main())
