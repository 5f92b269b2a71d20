"""Planner evaluation: per-case metrics, aggregates, and the paper's Table III layout.

Each per-case row names the case (unique ``name``), its image (``image_id``), its start and goal pixels and
every metric, so the case can be planned again alone (the diffusion planner seeds each query from its image,
start and goal, so a case plans the same alone and in any batch). Trust metrics beside the paper's:
``invalid_share`` (plans the planner marked invalid), ``collision_free_share_valid`` (valid plans with no
sample within the inflation radius), ``through_wall_share_valid`` (valid plans crossing an obstacle where the
way round in free space is longer) and the AUROC of the confidence for "this plan collides".

Ctrl-C or SIGTERM during :func:`evaluate_planner` stops the planning; the cases planned so far are scored and
raised as :class:`~impedance_diffusion.evaluation.interrupts.Interrupted` (``partial`` marked interrupted).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from tqdm import tqdm

from impedance_diffusion.errors import InputError, short_repr
from impedance_diffusion.evaluation.interrupts import Interrupted, sigterm_as_interrupt
from impedance_diffusion.evaluation.planner_cases import PlannerCase
from impedance_diffusion.planning.astar import AStarPlanner
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.metrics import auroc, compute_path_metrics, through_wall
from impedance_diffusion.planning.validity import path_collides

#: The paper's Table III, Diffusion Planner 1 (path m, collision ratio, goal error m, total turning rad).
PAPER_P1: dict[str, tuple[str, float, float, float, float]] = {
    "E1": ("Cyl.-Gate", 2.013, 0.186, 0.026, 10.541),
    "E2": ("2 Cyl.-Gate", 2.148, 0.352, 0.044, 9.254),
    "E3": ("Cyl.-Gate-Chair", 2.093, 0.338, 0.016, 11.333),
    "E4": ("Chair-Trolley", 2.198, 0.486, 0.050, 9.811),
    "E5": ("5 Cyl.", 2.105, 0.693, 0.044, 9.190),
    "E6": ("4 Cyl.-Human", 2.078, 0.380, 0.044, 9.893),
    "E7": ("Human-Chair", 2.338, 0.318, 0.034, 8.099),
    "E8": ("2 Human", 2.339, 0.036, 0.045, 7.117),
}
METRIC_KEYS = ("collision_ratio", "goal_error_m", "total_turning_rad", "path_length_m", "length_ratio_astar")
#: A plan counts as generated when it starts and ends within this many pixels of the query's start and goal.
GENERATION_TOLERANCE_PX = 1.5


def _plans(
    planner_name: str,
    cases: Sequence[PlannerCase],
    diffusion_planner,
    batch_size: int,
    progress: bool,
    plans: list[Plan | None],
    use_occupancy: bool = True,
) -> list[Plan | None]:
    """Plan every case, appending to ``plans`` as it goes (what is there survives an interrupt)."""
    bar = tqdm(total=len(cases), desc=f"eval {planner_name}", disable=not progress, unit="case")
    if planner_name == "astar":
        astar = AStarPlanner()
        for case in cases:
            try:
                plan = astar.plan_on_grid(case.occupancy, case.start_px, case.goal_px)
                path_px = plan.path_px.copy()
                path_px[0], path_px[-1] = case.start_px, case.goal_px  # exact query points, not cell centres
                plans.append(replace(plan, path_px=path_px))
            except InputError:
                plans.append(None)
            bar.update()
    elif planner_name == "diffusion":
        if diffusion_planner is None:
            raise InputError("diffusion evaluation needs a loaded DiffusionPlanner")
        for i in range(0, len(cases), batch_size):
            chunk = cases[i : i + batch_size]
            plans.extend(
                diffusion_planner.plan_batch(
                    [c.image for c in chunk],
                    [c.start_px for c in chunk],
                    [c.goal_px for c in chunk],
                    [_estimate(c) if use_occupancy else None for c in chunk],
                )
            )
            bar.update(len(chunk))
    else:
        raise InputError(f"unknown planner {short_repr(planner_name)}: expected astar or diffusion")
    bar.close()
    return plans


def _estimate(case: PlannerCase):
    """The occupancy estimate the planner's validity check gets for ``case``."""
    return case.estimate if case.estimate is not None else case.occupancy


def evaluate_planner(
    planner_name: str,
    cases: Sequence[PlannerCase],
    diffusion_planner=None,
    batch_size: int = 16,
    progress: bool = True,
    use_occupancy: bool = True,
) -> dict:
    """Evaluate on ``cases``; returns ``{"aggregate": {...}, "groups": {...}, "per_sample": [...]}``.

    Args:
        planner_name: ``astar`` or ``diffusion``.
        cases: the cases.
        diffusion_planner: the loaded diffusion planner (``diffusion`` only).
        batch_size: diffusion queries per batch (results do not depend on it).
        progress: show a progress bar.
        use_occupancy: give the diffusion planner each case's occupancy estimate for its validity check
            (False: only the probability test).

    Raises:
        InputError: no cases, or an unknown planner.
        Interrupted: Ctrl-C or SIGTERM; ``partial`` scores the cases planned so far (``"interrupted": True``).
    """
    if not cases:
        raise InputError("no evaluation cases")
    plans: list[Plan | None] = []
    try:
        with sigterm_as_interrupt():
            _plans(planner_name, cases, diffusion_planner, batch_size, progress, plans, use_occupancy)
    except KeyboardInterrupt as exc:
        partial = _score(planner_name, cases[: len(plans)], plans)
        partial.update(interrupted=True, num_cases_requested=len(cases))
        raise Interrupted(partial, "planner evaluation interrupted") from exc
    result = _score(planner_name, cases, plans)
    result["interrupted"] = False
    return result


def _case_row(case: PlannerCase, plan: Plan | None) -> dict:
    """One per-case row: identity, query pixels, validity and every metric."""
    row: dict = {
        "name": case.name,
        "image_id": case.image_id or case.name,
        "group": case.group,
        "start_px": [float(case.start_px[0]), float(case.start_px[1])],
        "goal_px": [float(case.goal_px[0]), float(case.goal_px[1])],
        "generated": False,
        "valid": False,
        "failure_reason": "no plan",
    }
    if plan is None or len(plan.path_px) < 2:
        return row
    ends_ok = (
        math.dist(plan.path_px[0], case.start_px) <= GENERATION_TOLERANCE_PX
        and math.dist(plan.path_px[-1], case.goal_px) <= GENERATION_TOLERANCE_PX
    )
    path_px = np.asarray(plan.path_px, dtype=float)
    path_m = case.pixels_to_metres(path_px)
    metrics = compute_path_metrics(
        path_m,
        case.goal_m,
        case.clearance_fn,
        case.reference_path_m,
        inflate_m=case.inflate_m,
        spacing_m=case.spacing_m,
    ).to_dict()
    obstacles = case.obstacles if case.obstacles is not None else case.occupancy
    row.update(
        metrics,
        generated=bool(ends_ok),
        valid=bool(plan.valid),
        failure_reason=plan.failure_reason,
        planner=plan.planner,
        fallback=plan.info.get("fallback"),
        inference_ms=plan.inference_ms,
        confidence=plan.confidence,
        min_probability=plan.info.get("min_probability"),
        num_candidates_tried=plan.info.get("num_candidates_tried"),
        collision_free=metrics["collision_ratio"] == 0.0,
        crosses_occupancy=path_collides(path_px, case.occupancy),
        through_wall=through_wall(path_px, obstacles),
    )
    return row


def _score(planner_name: str, cases: Sequence[PlannerCase], plans: Sequence[Plan | None]) -> dict:
    per_sample = [_case_row(case, plan) for case, plan in zip(cases, plans, strict=True)]
    names = [r["name"] for r in per_sample]
    if len(set(names)) != len(names):
        raise InputError("evaluation cases must have unique names")
    groups = defaultdict(list)
    for row in per_sample:
        groups[row["group"]].append(row)
    return {
        "planner": planner_name,
        "num_cases": len(cases),
        "aggregate": aggregate(per_sample),
        "groups": {name: aggregate(rows) for name, rows in sorted(groups.items())},
        "per_sample": per_sample,
    }


def _share(rows: Sequence[dict], key: str) -> float | None:
    return float(np.mean([bool(r[key]) for r in rows])) if rows else None


def _mean(rows: Sequence[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(values)) if values else None


def aggregate(rows: Sequence[dict]) -> dict:
    """Means of the metrics over generated plans, generation rate, inference time percentiles, and the trust
    metrics: invalid share, collision-free and through-wall shares (of valid plans and of all), AUROC."""
    generated = [r for r in rows if r["generated"]]
    valid = [r for r in generated if r["valid"]]
    out: dict = {"num_cases": len(rows), "generation_rate": len(generated) / len(rows) if rows else 0.0}
    for key in METRIC_KEYS:
        out[key] = _mean(generated, key)
    times = [r["inference_ms"] for r in rows if "inference_ms" in r]
    out["inference_ms_median"] = float(np.median(times)) if times else None
    out["inference_ms_p95"] = float(np.percentile(times, 95)) if times else None
    collisions = [r["collision_ratio"] for r in generated]
    out["collision_ratio_median"] = float(np.median(collisions)) if collisions else None
    out["collision_free_rate"] = float(np.mean([c == 0.0 for c in collisions])) if collisions else None
    out["invalid_share"] = 1.0 - len(valid) / len(rows) if rows else None
    out["num_valid"] = len(valid)
    out["num_fallback"] = sum(1 for r in generated if r.get("fallback") and r["valid"])
    out["collision_ratio_valid"] = _mean(valid, "collision_ratio")
    out["length_ratio_astar_valid"] = _mean(valid, "length_ratio_astar")
    out["collision_free_share_valid"] = _share(valid, "collision_free")
    out["through_wall_share_valid"] = _share(valid, "through_wall")
    out["through_wall_share"] = _share(generated, "through_wall")
    collides = np.array([not r["collision_free"] for r in generated], dtype=bool)
    for key in ("confidence", "min_probability"):
        scores = [r.get(key) for r in generated]
        ok = all(v is not None for v in scores) and len(scores) > 0
        # a low score should flag a colliding plan: rank by the negated score
        out[f"{key}_auroc_collides"] = auroc(-np.asarray(scores, dtype=float), collides) if ok else None
    return out


def table_iii(result: dict) -> str:
    """The paper's Table III layout (E1-E8) with our numbers beside the paper's P1 column (Markdown)."""
    lines = [
        "| Exp. | Scenario | Path (m) ours / P1 | Coll. (-) ours / P1 | Goal (m) ours / P1 | "
        "Turn (rad) ours / P1 | configs |",
        "|---|---|---|---|---|---|---|",
    ]
    for exp, (title, p_len, p_coll, p_goal, p_turn) in PAPER_P1.items():
        g = result["groups"].get(exp)
        if g is None:
            continue

        def fmt(value, digits=3):
            return "n/a" if value is None else f"{value:.{digits}f}"

        lines.append(
            f"| {exp} | {title} | {fmt(g['path_length_m'])} / {p_len:.3f} | "
            f"{fmt(g['collision_ratio'])} / {p_coll:.3f} | {fmt(g['goal_error_m'])} / {p_goal:.3f} | "
            f"{fmt(g['total_turning_rad'], 2)} / {p_turn:.2f} | {g['num_cases']} |"
        )
    a = result["aggregate"]
    p_mean = np.mean([v[1:] for v in PAPER_P1.values()], axis=0)
    lines.append(
        f"| all | mean | {a['path_length_m']:.3f} / {p_mean[0]:.3f} | {a['collision_ratio']:.3f} / 0.348 | "
        f"{a['goal_error_m']:.3f} / {p_mean[2]:.3f} | {a['total_turning_rad']:.2f} / 9.41 | "
        f"{a['num_cases']} |"
    )
    return "\n".join(lines)
