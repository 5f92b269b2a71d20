"""Benchmark: what the diffusion planner should plan on, measured on photoreal ceiling shots of the paper scenes.

Usage: python scripts/bench_plan_input.py [--scenarios 'src/impedance_diffusion/scenarios/paper/e*_a.yaml']
       [--modes perceived+bg,image+bg,perceived] [--out ~/.cache/impdiff/bench_plan_input] [--seed 1000]

Every scenario is rendered photoreal (:func:`~impedance_diffusion.scenes.photoreal.ceiling_shots.render_ceiling_shots`:
a drawn floor, light and sensor; the documented 1920x1080 ``pinhole:4.4,78`` camera; seed ``--seed`` + index),
with the same camera's empty arena. Each mode then runs the image-first mission exactly as ``impdiff run``
does (:func:`~impedance_diffusion.pipeline.run_mission`, the embedded reader, the shipped diffusion planner,
the scenario as the simulator's ground truth): ``perceived`` plans on the perceived world drawn in the
planner's training look, ``image`` on the rectified photograph; ``+bg`` gives the empty shot as
``--background``. A run's record (plan valid, flown, success, contacts, obstacles perceived, seconds) is written
to ``OUT/<scene>_<mode>.json`` as it ends, and a finished record is not run again (the benchmark resumes).
The photoreal renderer is the one the detector trains on: these scenes are held out (other seeds), the
renderer is not.
"""

from __future__ import annotations

import argparse
import glob
import json
import time
from pathlib import Path

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.flight.loop import FlightConfig
from impedance_diffusion.pipeline import MissionConfig, run_mission
from impedance_diffusion.planning.scenario_planning import make_planner
from impedance_diffusion.scenes.photoreal.ceiling_shots import render_ceiling_shots, straight_down_pinhole
from impedance_diffusion.world.cameras import PinholeCeilingCamera, parse_camera_spec
from impedance_diffusion.world.scenario_io import load_scenario

MODES = ("perceived+bg", "image+bg", "perceived", "image")


def _run(scenario, shots, camera, mode: str, planner) -> dict:
    plan_on, _, bg = mode.partition("+")
    config = MissionConfig(plan_on=plan_on, flight=FlightConfig(max_time_s=60.0, write_animation=False))
    t0 = time.perf_counter()
    record = {"scene": scenario.name, "mode": mode}
    try:
        result = run_mission(
            shots.scene,
            camera,
            scenario.start_m,
            scenario.goal_m,
            config,
            planner=planner,
            ground_truth=scenario,
            background=shots.empty if bg else None,
        )
    except ImpedanceDiffusionError as exc:
        record.update(
            plan_valid=False, flown=False, success=False, contacts=0, error=str(exc).splitlines()[0]
        )
    else:
        record.update(
            plan_valid=bool(result.plan.valid),
            flown=True,
            success=bool(result.flight.success),
            contacts=len(result.flight.collisions),
            failure_reason=result.flight.failure_reason,
            min_clearance_m=result.flight.metrics.get("min_clearance_m"),
            perceived=len(result.perception["obstacles"]) if result.perception else None,
        )
    record["seconds"] = round(time.perf_counter() - t0, 1)
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="src/impedance_diffusion/scenarios/paper/e*_a.yaml")
    parser.add_argument("--modes", default="perceived+bg,image+bg,perceived")
    parser.add_argument("--out", default=str(Path.home() / ".cache/impdiff/bench_plan_input"))
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    modes = args.modes.split(",")
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f"--modes: unknown {unknown}; choose from {list(MODES)}")
    out = Path(args.out).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    ceiling = PinholeCeilingCamera()
    planner = make_planner("diffusion")
    records = []
    for i, path in enumerate(sorted(glob.glob(args.scenarios))):
        scenario = load_scenario(path)
        arena_m = (scenario.arena.width_m, scenario.arena.height_m)
        shots = None
        for mode in modes:
            record_path = out / f"{scenario.name}_{mode}.json"
            if record_path.exists():
                records.append(json.loads(record_path.read_text()))
                continue
            if shots is None:
                lens = straight_down_pinhole(PinholeCeilingCamera(centre_m=(arena_m[0] / 2, arena_m[1] / 2)))
                shots = render_ceiling_shots(scenario, lens, args.seed + i)
            camera, _ = parse_camera_spec(
                f"pinhole:{ceiling.height_m},{ceiling.diagonal_fov_deg}",
                ceiling.width_px,
                ceiling.height_px,
                arena_m,
            )
            record = _run(scenario, shots, camera, mode, planner)
            write_json_atomic(record_path, record)
            records.append(record)
            print(json.dumps(record), flush=True)
    print("| mode | scenes | valid plans | flown | success | contacts |")
    print("|---|---|---|---|---|---|")
    for mode in modes:
        rs = [r for r in records if r["mode"] == mode]
        print(
            f"| {mode} | {len(rs)} | {sum(r['plan_valid'] for r in rs)} | {sum(r['flown'] for r in rs)} "
            f"| {sum(r['success'] for r in rs)} | {sum(r['contacts'] for r in rs)} |"
        )


if __name__ == "__main__":
    main()
