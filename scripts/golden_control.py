"""Golden summaries of the swarm controller: record flights once, compare a later tree against them.

Usage (P1 / P2 sets: store their plans first with ``plans --planners diffusion fpv``):
    python scripts/golden_control.py plans --planners astar diffusion fpv --out tests/golden/plans
    python scripts/golden_control.py record --sets paper_astar walkers followers --out DIR [--shape-setpoints]
        [--flown-slot-push] [--[no-]space-time]
    python scripts/golden_control.py compare --golden DIR [--sets ...] [--only SCENE ...]

Every set flies the paper's scenes (``scenarios/paper/index.yaml``) on STORED plans (``tests/golden/plans/
<planner>.npz``, written by ``plans``), so a comparison reads the controller alone, not the planners:

- ``paper_<planner>``: the campaign (``impdiff campaign --runs 5``: campaign settings, re-planning on the A*
  policy, ``default_rng([0, scene, run])``), 20 scenes x 5 runs;
- ``walkers``: ``scripts/bench_people.py``'s sweep on A* plans (E7/E8 x 0.35/0.7/1.0/1.4 m/s x 5 runs, no
  re-planning);
- ``followers``: ``scripts/bench_many_followers.py`` (20 scenes x 8 and 16 followers, 1 run, A* plans).

A run's record holds its outcome (success, failure, contacts, per-class min clearance, passing speeds, yields,
re-plans, the largest formation error en route, the open-space formation RMS and the same en route) and a digest
of its trajectory (step count, final positions, sums of all positions and setpoints, and a time-weighted sum)
that ``compare`` checks to ``--tol`` (relative, default 1e-9).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.evaluation.campaign import CampaignConfig, load_campaign_entries
from impedance_diffusion.flight.loop import fly
from impedance_diffusion.planning.scenario_planning import make_planner, plan_on_scenario, replan_on_snapshot
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario import Scenario

REPO = Path(__file__).resolve().parents[1]
INDEX = REPO / "scenarios" / "paper" / "index.yaml"
PLANS = REPO / "tests" / "golden" / "plans"
WALKER_SPEEDS_M_S = (0.35, 0.7, 1.0, 1.4)
SETS = ("paper_astar", "paper_diffusion", "paper_fpv", "walkers", "followers")
OUTCOME_KEYS = (
    "success",
    "failure_reason",
    "collisions",
    "drone_contacts",
    "time_to_goal_s",
    "min_clearance_m",
    "follower_speed_passing_m_s",
    "leader_speed_passing_m_s",
    "yields",
    "replans",
    "formation_error_max_en_route_m",
    "formation_error_open_rms_m",
    "formation_error_open_rms_en_route_m",
)

logger = logging.getLogger("golden_control")


def campaign_flight_config(
    shape_setpoints: bool = False, flown_slot_push: bool = False, space_time: bool | None = None
):
    """The campaign's flight settings without plots (what every golden set flies with); ``shape_setpoints``:
    with setpoint shaping (``ShapingConfig.enabled``) whatever its default; ``flown_slot_push``: with the
    drone--obstacle push evaluated where the followers fly their targets and its return led
    (``ObstacleImpedanceConfig.at_flown_slot`` and ``lead_return``); ``space_time``: with (True) or
    without (False) the leader's space-time plan among people (``PeopleConfig.space_time``; None: its
    default)."""
    campaign = CampaignConfig()
    flight = campaign.flight.with_shaped_setpoints() if shape_setpoints else campaign.flight
    if flown_slot_push:
        ctl = flight.controller
        imp = replace(ctl.obstacle_impedance, at_flown_slot=True, lead_return=True)
        flight = replace(flight, controller=replace(ctl, obstacle_impedance=imp))
    if space_time is not None:
        flight = flight.with_people_plan(space_time)
    return replace(
        flight,
        start_jitter_m=campaign.start_jitter_m,
        simulator=replace(flight.simulator, pose_noise_m=campaign.pose_noise_m),
        write_plots=False,
        write_animation=False,
    )


def with_walking_speed(scenario: Scenario, speed_m_s: float) -> Scenario:
    """``scenario`` with every moving obstacle walking at ``speed_m_s`` (every leg, pauses kept), as
    ``scripts/bench_people.py`` sets it."""
    obstacles = []
    for o in scenario.obstacles:
        if o.motion is not None:
            changes: dict[str, object] = {"speed_m_s": speed_m_s}
            if o.motion.leg_speeds_m_s is not None:
                changes["leg_speeds_m_s"] = (speed_m_s,) * len(o.motion.leg_speeds_m_s)
            o = replace(o, motion=replace(o.motion, **changes))
        obstacles.append(o)
    return replace(scenario, obstacles=tuple(obstacles))


def write_plans(planners: list[str], out: Path) -> None:
    """Plan every paper scene with each planner and store the paths (float64) and validity as ``<name>.npz``."""
    from impedance_diffusion.planning.validity import ValidityConfig

    out.mkdir(parents=True, exist_ok=True)
    for name in planners:
        planner = make_planner(name)
        if name == "fpv" and hasattr(planner, "validity"):
            planner.validity = ValidityConfig(fallback="astar")  # the campaign's --fallback astar
        arrays: dict[str, np.ndarray] = {}
        for e in load_campaign_entries(INDEX):
            t0 = time.perf_counter()
            plan = plan_on_scenario(planner, e.scenario)
            arrays[e.scenario.name] = np.asarray(plan.path_m, np.float64)
            arrays[e.scenario.name + ".valid"] = np.asarray(bool(plan.valid))
            logger.info("%s %s: %.1f s", name, e.scenario.name, time.perf_counter() - t0)
        np.savez_compressed(out / f"{name}.npz", **arrays)


def _planner_of(set_name: str) -> str:
    """The planner whose stored plans a set flies (the walker and follower sets fly A* plans)."""
    return set_name.removeprefix("paper_") if set_name.startswith("paper_") else "astar"


def load_plans(name: str) -> dict[str, tuple[np.ndarray, bool]]:
    """``scene -> (path (M, 2), valid)`` of the stored plans of planner ``name``."""
    with np.load(PLANS / f"{name}.npz") as data:
        return {k: (data[k], bool(data[k + ".valid"])) for k in data.files if not k.endswith(".valid")}


def digest(result) -> dict[str, object]:
    """A trajectory digest: step count, final positions and sums that move with any change of a sample."""
    log = result.log
    weights = np.arange(1, log.num_steps + 1, dtype=np.float64)[:, None, None]
    return {
        "steps": int(log.num_steps),
        "final_pos_m": log.pos_m[-1].tolist() if log.num_steps else [],
        "sum_pos_m": float(log.pos_m.sum()),
        "sum_setpoints_m": float(log.setpoints_m.sum()),
        "sum_abs_setpoints_m": float(np.abs(log.setpoints_m).sum()),
        "weighted_setpoints_m": float((log.setpoints_m * weights).sum() / max(log.num_steps, 1)),
        "sum_vel_m_s": float(log.vel_m_s.sum()),
    }


def record(result, **keys) -> dict[str, object]:
    m = result.metrics
    out: dict[str, object] = dict(keys)
    out.update({k: m.get(k) for k in OUTCOME_KEYS})
    out["contact_classes"] = sorted(c["obstacle_class"] for c in m["collision_events"])
    out["digest"] = digest(result)
    return out


def runs_of(set_name: str, only: set[str] | None = None):
    """``(keys, scenario, path, rng, replanner)`` of every flight of a set (``only``: these scenes)."""
    entries = list(enumerate(load_campaign_entries(INDEX)))
    if set_name.startswith("paper_"):
        plans = load_plans(set_name.removeprefix("paper_"))
        for i, e in entries:
            if only and e.scenario.name not in only:
                continue
            path, valid = plans[e.scenario.name]
            for k in range(5):
                yield (
                    {"scenario": e.scenario.name, "run": k, "valid_plan": valid},
                    e.scenario,
                    path,
                    np.random.default_rng([0, i, k]),
                    replan_on_snapshot,
                )
    elif set_name == "walkers":
        plans = load_plans("astar")
        dynamic = [e for _, e in entries if e.scenario.is_dynamic]
        for speed in WALKER_SPEEDS_M_S:
            for i, e in enumerate(dynamic):
                if only and e.scenario.name not in only:
                    continue
                scenario = with_walking_speed(e.scenario, speed)
                for k in range(5):
                    yield (
                        {"scenario": e.scenario.name, "speed_m_s": speed, "run": k},
                        scenario,
                        plans[e.scenario.name][0],
                        np.random.default_rng([0, i, k]),
                        None,
                    )
    elif set_name == "followers":
        plans = load_plans("astar")
        for followers in (8, 16):
            for i, e in entries:
                if only and e.scenario.name not in only:
                    continue
                scenario = replace(e.scenario, swarm=replace(e.scenario.swarm, num_followers=followers))
                yield (
                    {"scenario": e.scenario.name, "followers": followers, "run": 0},
                    scenario,
                    plans[e.scenario.name][0],
                    np.random.default_rng([0, i, 0]),
                    None,
                )
    else:
        raise SystemExit(f"unknown set {set_name!r} (one of {', '.join(SETS)})")


def fly_set(
    set_name: str,
    only: set[str] | None = None,
    select=None,
    shape_setpoints: bool = False,
    flown_slot_push: bool = False,
    space_time: bool | None = None,
) -> list[dict]:
    """Records of the flights of a set (``only``: these scenes; ``select``: runs whose keys it accepts;
    ``shape_setpoints``, ``flown_slot_push``, ``space_time``: as :func:`campaign_flight_config`)."""
    table = default_parameter_table()
    cfg = campaign_flight_config(shape_setpoints, flown_slot_push, space_time)
    rows = []
    for keys, scenario, path, rng, replanner in runs_of(set_name, only):
        if select is not None and not select(keys):
            continue
        if keys.get("valid_plan") is False:
            rows.append({**keys, "success": False, "failure_reason": "invalid_plan"})
            continue
        t0 = time.perf_counter()
        result = fly(scenario, path, table, cfg, rng=rng, replanner=replanner)
        rows.append(record(result, **keys))
        logger.info("%s %s: %s (%.1f s)", set_name, keys, result.success, time.perf_counter() - t0)
    return rows


def summary(rows: list[dict]) -> dict[str, object]:
    """Totals of a set: runs, successes, runs with contact, smallest clearance per class."""
    clearance: dict[str, float] = {}
    for r in rows:
        for cls, v in (r.get("min_clearance_m") or {}).items():
            if v is not None:
                clearance[cls] = min(clearance.get(cls, math.inf), v)
    return {
        "runs": len(rows),
        "successes": sum(bool(r["success"]) for r in rows),
        "runs_with_contact": sum((r.get("collisions") or 0) > 0 for r in rows),
        "min_clearance_m": dict(sorted(clearance.items())),
    }


def _run_key(row: dict) -> tuple:
    return tuple((k, row.get(k)) for k in ("scenario", "speed_m_s", "followers", "run"))


def differences(golden: object, new: object, tol: float, where: str = "") -> list[str]:
    """Human-readable differences of two JSON values; floats compared to ``tol`` (relative, at least 1e-12 m)."""
    if isinstance(golden, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(golden) | set(new)):
            if k not in golden or k not in new:
                out.append(f"{where}.{k}: only in {'golden' if k in golden else 'new'}")
            else:
                out += differences(golden[k], new[k], tol, f"{where}.{k}")
        return out
    if isinstance(golden, list) and isinstance(new, list):
        if len(golden) != len(new):
            return [f"{where}: length {len(golden)} -> {len(new)}"]
        return [
            d
            for i, (a, b) in enumerate(zip(golden, new, strict=True))
            for d in differences(a, b, tol, f"{where}[{i}]")
        ]
    if isinstance(golden, float | int) and isinstance(new, float | int) and not isinstance(golden, bool):
        if abs(golden - new) > tol * max(1.0, abs(golden), abs(new)):
            return [f"{where}: {golden!r} -> {new!r}"]
        return []
    return [] if golden == new else [f"{where}: {golden!r} -> {new!r}"]


def compare_rows(golden_rows: list[dict], new_rows: list[dict], tol: float = 1e-9) -> list[str]:
    """Differences per run (runs matched by scene, speed, followers and run)."""
    by_key = {_run_key(r): r for r in golden_rows}
    out = []
    for r in new_rows:
        g = by_key.get(_run_key(r))
        if g is None:
            out.append(f"{_run_key(r)}: not in the golden set")
            continue
        out += [f"{dict(_run_key(r))}{d}" for d in differences(g, r, tol)]
    return out


def golden_file(folder: Path, set_name: str) -> Path:
    return folder / f"{set_name}.json"


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("impedance_diffusion").setLevel(logging.WARNING)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plans")
    p.add_argument("--planners", nargs="+", default=["astar", "diffusion", "fpv"])
    p.add_argument("--out", type=Path, default=PLANS)
    for name in ("record", "compare"):
        p = sub.add_parser(name)
        p.add_argument("--sets", nargs="+", default=None, help="default: every set whose plans are stored")
        p.add_argument("--only", nargs="*", default=None, help="only these scenes")
        p.add_argument("--tol", type=float, default=1e-9)
        p.add_argument("--shape-setpoints", action="store_true", help="fly with setpoint shaping on")
        p.add_argument(
            "--flown-slot-push",
            action="store_true",
            help="fly with the drone--obstacle push evaluated where the followers fly their targets",
        )
        p.add_argument(
            "--space-time",
            action=argparse.BooleanOptionalAction,
            default=None,
            help="fly with (or, --no-space-time, without) the leader's space-time plan among people "
            "(default: the controller's default, on)",
        )
        if name == "record":
            p.add_argument("--out", type=Path, required=True)
        else:
            p.add_argument("--golden", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.command == "plans":
        write_plans(args.planners, args.out)
        return 0
    only = set(args.only) if args.only else None
    if args.sets is None:
        args.sets = [s for s in SETS if (PLANS / f"{_planner_of(s)}.npz").exists()]
    failed = False
    for set_name in args.sets:
        rows = fly_set(
            set_name,
            only,
            shape_setpoints=args.shape_setpoints,
            flown_slot_push=args.flown_slot_push,
            space_time=args.space_time,
        )
        if args.command == "record":
            args.out.mkdir(parents=True, exist_ok=True)
            data = {"set": set_name, "summary": summary(rows), "runs": rows}
            golden_file(args.out, set_name).write_text(json.dumps(data, indent=None, separators=(",", ":")))
            logger.info("%s: %s", set_name, json.dumps(data["summary"]))
        else:
            golden = json.loads(golden_file(args.golden, set_name).read_text())
            diffs = compare_rows(golden["runs"], rows, args.tol)
            moved = sorted({d.split("}")[0] + "}" for d in diffs})
            logger.info("%s: %d runs, %d differ, summary %s", set_name, len(rows), len(moved), summary(rows))
            for d in diffs[:200]:
                logger.info("  %s", d)
            failed |= bool(diffs)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
