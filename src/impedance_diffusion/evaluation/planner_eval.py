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
#: The paper's Table III, Diffusion Planner 2 (the FPV planner), in the layout of ``PAPER_P1``.
PAPER_P2: dict[str, tuple[str, float, float, float, float]] = {
    "E1": ("Cyl.-Gate", 2.191, 0.067, 0.028, 7.279),
    "E2": ("2 Cyl.-Gate", 2.235, 0.146, 0.047, 9.022),
    "E3": ("Cyl.-Gate-Chair", 2.270, 0.369, 0.147, 8.553),
    "E4": ("Chair-Trolley", 2.191, 0.295, 0.050, 10.216),
    "E5": ("5 Cyl.", 2.351, 0.447, 0.045, 11.812),
    "E6": ("4 Cyl.-Human", 2.366, 0.447, 0.045, 9.304),
    "E7": ("Human-Chair", 2.354, 0.119, 0.034, 15.313),
    "E8": ("2 Human", 2.509, 0.085, 0.047, 16.760),
}
#: The paper's stated means over E1-E8 (collision ratio, total turning rad) of P1 and P2.
PAPER_MEANS = {"diffusion": (0.348, 9.41), "fpv": (0.246, 11.03)}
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
                    [c.route_estimate if use_occupancy else None for c in chunk],
                )
            )
            bar.update(len(chunk))
    elif planner_name == "fpv":
        if diffusion_planner is None:
            raise InputError("fpv evaluation needs a loaded TwoStageFPVPlanner")
        for case in cases:
            plans.append(_fpv_plan(diffusion_planner, case))
            bar.update()
    else:
        raise InputError(f"unknown planner {short_repr(planner_name)}: expected astar, diffusion or fpv")
    bar.close()
    return plans


def _fpv_plan(planner, case: PlannerCase) -> Plan:
    """The FPV planner on a case's scene (it renders its own views); ``path_px`` in the case's pixels."""
    if case.scenario is None or case.metres_to_pixels is None:
        raise InputError(
            f"case {short_repr(case.name)}: the fpv planner needs a 3-D scene (paper scenarios or a data split)"
        )
    plan = planner.plan_scenario(case.scenario)
    path_m = np.asarray(plan.path_m, dtype=float)
    return replace(plan, path_px=np.asarray(case.metres_to_pixels(path_m), dtype=float), path_m=path_m)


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
        planner_name: ``astar``, ``diffusion`` or ``fpv``.
        cases: the cases.
        diffusion_planner: the loaded diffusion planner (``diffusion``), or the
            :class:`~impedance_diffusion.planning.fpv.TwoStageFPVPlanner` (``fpv``; cases need a scenario).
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
        and plan.info.get("goal_reached", True)  # an FPV plan whose stages never reached the goal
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
    if "num_stages" in plan.info:
        row.update(num_stages=plan.info["num_stages"], stage_ms=plan.info.get("stage_ms"))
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
    out["min_clearance_m"] = _mean(generated, "min_clearance_m")
    if any("num_stages" in r for r in rows):
        out["num_stages_mean"] = _mean(rows, "num_stages")
        out["num_stages_max"] = max((r["num_stages"] for r in rows if "num_stages" in r), default=None)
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


def _fmt(value, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def table_iii(result: dict) -> str:
    """The paper's Table III layout (E1-E8) with our numbers beside the paper's column of the same planner
    (P2 for ``fpv``, P1 otherwise), as Markdown."""
    fpv = result.get("planner") == "fpv"
    paper, tag = (PAPER_P2, "P2") if fpv else (PAPER_P1, "P1")
    lines = [
        f"| Exp. | Scenario | Path (m) ours / {tag} | Coll. (-) ours / {tag} | Goal (m) ours / {tag} | "
        f"Turn (rad) ours / {tag} | configs |",
        "|---|---|---|---|---|---|---|",
    ]
    for exp, (title, p_len, p_coll, p_goal, p_turn) in paper.items():
        g = result["groups"].get(exp)
        if g is None:
            continue
        lines.append(
            f"| {exp} | {title} | {_fmt(g['path_length_m'])} / {p_len:.3f} | "
            f"{_fmt(g['collision_ratio'])} / {p_coll:.3f} | {_fmt(g['goal_error_m'])} / {p_goal:.3f} | "
            f"{_fmt(g['total_turning_rad'], 2)} / {p_turn:.2f} | {g['num_cases']} |"
        )
    a = result["aggregate"]
    p_mean = np.mean([v[1:] for v in paper.values()], axis=0)
    coll, turn = PAPER_MEANS["fpv" if fpv else "diffusion"]
    lines.append(
        f"| all | mean | {_fmt(a['path_length_m'])} / {p_mean[0]:.3f} | {_fmt(a['collision_ratio'])} / {coll:.3f} | "
        f"{_fmt(a['goal_error_m'])} / {p_mean[2]:.3f} | {_fmt(a['total_turning_rad'], 2)} / {turn:.2f} | "
        f"{a['num_cases']} |"
    )
    return "\n".join(lines)


def table_iii_p1_p2(p1: dict, p2: dict) -> str:
    """Table III with three columns per metric: ours P1 (``diffusion``), ours P2 (``fpv``), paper P1 / P2.

    Args:
        p1: :func:`evaluate_planner` result of the top-view planner on the paper scenarios.
        p2: the same for the FPV planner.
    """
    keys = (("path_length_m", 3), ("collision_ratio", 3), ("goal_error_m", 3), ("total_turning_rad", 2))
    head = " | ".join(
        f"{name} ours P1 | ours P2 | paper P1 / P2" for name in ("Path (m)", "Coll.", "Goal (m)", "Turn")
    )
    lines = [f"| Exp. | Scenario | {head} | P2 stages | P2 min clr (m) |", "|---|---|" + "---|" * 14]

    def row(exp: str, title: str, g1: dict | None, g2: dict | None, paper1, paper2) -> str:
        cells = []
        for k, (key, digits) in enumerate(keys):
            cells += [
                _fmt(None if g1 is None else g1[key], digits),
                _fmt(None if g2 is None else g2[key], digits),
                f"{paper1[k]:.{digits}f} / {paper2[k]:.{digits}f}",
            ]
        stages = _fmt(None if g2 is None else g2.get("num_stages_mean"), 2)
        clearance = _fmt(None if g2 is None else g2.get("min_clearance_m"), 3)
        return f"| {exp} | {title} | {' | '.join(cells)} | {stages} | {clearance} |"

    for exp, (title, *paper1) in PAPER_P1.items():
        g1, g2 = p1["groups"].get(exp), p2["groups"].get(exp)
        if g1 is None and g2 is None:
            continue
        lines.append(row(exp, title, g1, g2, paper1, PAPER_P2[exp][1:]))
    m1 = np.mean([v[1:] for v in PAPER_P1.values()], axis=0)
    m2 = np.mean([v[1:] for v in PAPER_P2.values()], axis=0)
    m1[1], m1[3] = PAPER_MEANS["diffusion"]
    m2[1], m2[3] = PAPER_MEANS["fpv"]
    lines.append(row("all", "mean", p1["aggregate"], p2["aggregate"], m1, m2))
    return "\n".join(lines)
