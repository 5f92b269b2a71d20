"""Flight campaigns: every scenario of a set flown several times with seeded variations.

:func:`run_campaign` flies each scenario ``runs`` times along the path a
:class:`~impedance_diffusion.planning.base.Planner` plans on it (through
:func:`~impedance_diffusion.planning.scenario_planning.plan_on_scenario`: the A* policy, or a learned planner),
each run with its own generator
``default_rng([seed, scenario_index, run])`` drawing the start jitter and the simulator's pose noise. It
writes ``summary.json`` (aggregates and the per-run list) and ``report.md`` (ours beside the paper's figures).

Scenario sets: an index YAML with a ``configurations`` list of ``{file, type}`` entries (``file`` relative to
the index and, unless ``allow_outside_index``, inside the index's folder), or a list of scenario files.

Per-run flight folders are ``flights/<name>/run<k>`` under the output folder, ``<name>`` made from the
scenario's name by :func:`~impedance_diffusion.atomic_io.safe_name` (one plain path component, unique per
scenario), so no scenario can write outside the output folder. Ctrl-C or SIGTERM writes the summary of the
runs finished so far, marked ``"interrupted": true``, and raises
:class:`~impedance_diffusion.evaluation.interrupts.Interrupted`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from impedance_diffusion.atomic_io import (
    path_inside,
    prepare_output_dir,
    safe_name,
    write_json_atomic,
    write_text_atomic,
)
from impedance_diffusion.control.parameter_source import ParameterSource
from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, OutputError, field_error
from impedance_diffusion.evaluation.index_paths import resolve_index_entry
from impedance_diffusion.evaluation.interrupts import Interrupted, sigterm_as_interrupt
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.base import Planner
from impedance_diffusion.planning.scenario_planning import plan_on_scenario, replan_on_snapshot
from impedance_diffusion.validation import check_bool, check_choice, check_int, check_range, set_checked
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_io import load_scenario
from impedance_diffusion.yaml_io import read_yaml

logger = logging.getLogger(__name__)

MAX_CAMPAIGN_RUNS = 1000
"""Most runs per configuration of one campaign."""

#: The paper's execution results (P1 = top-view planner), for the report.
PAPER_RESULTS = {
    "runs": 100,
    "success_rate": 0.92,
    "follower_speed_hard_m_s": (1.0, 1.2),
    "follower_speed_soft_m_s": (0.6, 1.0),
}


#: Fastest walking speed a human-speed sweep accepts (the scenario format's limit on motion speeds).
MAX_HUMAN_SPEED_M_S = 5.0
#: Per-flight event counters summed into the summary (0 where a flight's metrics do not report them).
COUNTERS = ("yields", "replans")
#: Per-flight durations summed into the summary (seconds).
DURATIONS = ("yield_time_s",)


@dataclass(frozen=True)
class CampaignEntry:
    """One scenario of a campaign: its file, its scenario type (E1..E8, or "" when unknown), the scenario
    and, in a human-speed sweep, the speed its walking humans were set to (m/s)."""

    path: Path
    type: str
    scenario: Scenario
    human_speed_m_s: float | None = None


def walking_humans(scenario: Scenario) -> list[str]:
    """Names of the scenario's humans that move."""
    return [o.name for o in scenario.obstacles if o.kind == "human" and o.motion is not None]


def with_human_speed(scenario: Scenario, speed_m_s: float) -> Scenario:
    """The scenario with every walking human at ``speed_m_s`` (absolute, m/s).

    The walker's ``speed_m_s`` becomes ``speed_m_s``; per-leg speeds, where given, are scaled by the same
    factor, so their ratios (a slower leg stays slower) are kept. Standing humans and other classes are
    unchanged; the name gets ``_human<speed>m_s``.
    """
    check_range("with_human_speed", "speed_m_s", speed_m_s, 0.0, MAX_HUMAN_SPEED_M_S, low_open=True)
    obstacles = []
    for o in scenario.obstacles:
        if o.kind == "human" and o.motion is not None:
            factor = speed_m_s / o.motion.speed_m_s
            legs = o.motion.leg_speeds_m_s
            if legs is not None:
                legs = tuple(min(v * factor, MAX_HUMAN_SPEED_M_S) for v in legs)
            motion = replace(o.motion, speed_m_s=float(speed_m_s), leg_speeds_m_s=legs)
            o = replace(o, motion=motion)
        obstacles.append(o)
    return replace(scenario, obstacles=tuple(obstacles), name=f"{scenario.name}_human{speed_m_s:g}m_s")


def human_speed_entries(entries: Sequence[CampaignEntry], speeds_m_s: Sequence[float]) -> list[CampaignEntry]:
    """Each entry with walking humans once per speed (:func:`with_human_speed`); entries without any are
    left out (logged), as the sweep does not change them."""
    out: list[CampaignEntry] = []
    for entry in entries:
        if not walking_humans(entry.scenario):
            logger.info("human-speed sweep: %s has no walking human, left out", entry.scenario.name)
            continue
        for v in speeds_m_s:
            out.append(replace(entry, scenario=with_human_speed(entry.scenario, v), human_speed_m_s=float(v)))
    if not out:
        raise ConfigError("campaign --human-speed: none of the scenarios has a walking human")
    return out


@dataclass(frozen=True)
class CampaignConfig:
    """Settings of a campaign.

    Attributes:
        flight: settings of every flight (plots and animation are written per run only as ``write_flights``
            says).
        pose_noise_m: simulator pose noise of every run (the draws differ per run).
        start_jitter_m: start position jitter of every run.
        write_flights: ``"none"``, ``"first"`` (the first run of each scenario) or ``"all"``: per-run folders
            ``flights/<scenario>/run<k>`` with the outputs of :func:`~impedance_diffusion.flight.fly`.
        plan_per_run: call the planner for every run instead of once per scenario (stochastic planners).
        human_speeds_m_s: a human-speed sweep: every scenario with walking humans is flown once per speed
            with every walking human at that speed (:func:`with_human_speed`); scenarios without one are left
            out. None: the scenarios as they are.
        allow_invalid: fly a plan its planner marked invalid (by default such a run fails with
            ``"invalid_plan"`` and nothing is flown, as ``impdiff fly`` refuses it).
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(max_time_s=40.0))
    pose_noise_m: float = 0.0005
    start_jitter_m: float = 0.03
    write_flights: str = "first"
    plan_per_run: bool = False
    human_speeds_m_s: tuple[float, ...] | None = None
    allow_invalid: bool = False

    def __post_init__(self) -> None:
        if self.human_speeds_m_s is not None:
            speeds = tuple(self.human_speeds_m_s)
            if not speeds:
                raise field_error("CampaignConfig", "human_speeds_m_s", speeds, "expected at least one speed")
            for v in speeds:
                check_range("CampaignConfig", "human_speeds_m_s", v, 0.0, MAX_HUMAN_SPEED_M_S, low_open=True)
            object.__setattr__(self, "human_speeds_m_s", tuple(float(v) for v in speeds))
        if not isinstance(self.flight, FlightConfig):
            raise field_error("CampaignConfig", "flight", self.flight, "must be a FlightConfig")
        for name in ("pose_noise_m", "start_jitter_m"):
            set_checked(self, name, check_range("CampaignConfig", name, getattr(self, name), 0.0, 10.0))
        check_choice("CampaignConfig", "write_flights", self.write_flights, ("none", "first", "all"))
        check_bool("CampaignConfig", "allow_invalid", self.allow_invalid)


def load_campaign_entries(
    source: str | Path | Sequence[str | Path], allow_outside_index: bool = False
) -> list[CampaignEntry]:
    """Read an index YAML (``configurations: [{file, type}, ...]``) or a list of scenario files.

    Args:
        source: an index YAML, one scenario file, or a list of scenario files.
        allow_outside_index: accept index entries outside the index's folder (links followed).

    Raises:
        ConfigError: a bad index, an entry outside the index's folder, or an unreadable scenario (messages name
            the file and never quote its content).
    """
    if isinstance(source, str | Path):
        path = Path(source)
        data = read_yaml(path, expect=None, what="campaign index")
        if not isinstance(data, dict) or "configurations" not in data:
            return [CampaignEntry(path, "", load_scenario(path))]  # a single scenario file
        items = data["configurations"]
        if not isinstance(items, list) or not items:
            raise field_error(str(path), "configurations", items, "expected a non-empty list")
        entries = []
        for i, item in enumerate(items):
            if not isinstance(item, dict) or not isinstance(item.get("file"), str):
                raise field_error(str(path), f"configurations[{i}]", item, "expected a mapping with 'file'")
            file = resolve_index_entry(path, item["file"], f"configurations[{i}].file", allow_outside_index)
            entries.append(CampaignEntry(file, str(item.get("type", "")), load_scenario(file)))
        return entries
    paths = [Path(p) for p in source]
    if not paths:
        raise ConfigError("campaign: no scenario files given")
    return [CampaignEntry(p, "", load_scenario(p)) for p in paths]


def _run_record(
    entry: CampaignEntry, index: int, run: int, seed: int, metrics: dict | None, error: str | None
):
    if metrics is None:
        return {
            "scenario": entry.scenario.name,
            "file": str(entry.path),
            "type": entry.type,
            "run": run,
            "seed": [seed, index, run],
            "human_speed_m_s": entry.human_speed_m_s,
            "success": False,
            "failure_reason": error,
            "collisions": 0,
            "yields": 0,
            "replans": 0,
            "yield_time_s": 0.0,
        }
    keep = (
        "success",
        "failure_reason",
        "time_to_goal_s",
        "collisions",
        "follower_min_clearance_m",
        "min_clearance_m",
        "min_inter_drone_m",
        "follower_speed_near_m_s",
        "follower_speed_near_all_m_s",
        "follower_speed_passing_m_s",
        "leader_speed_near_m_s",
        "leader_speed_passing_m_s",
        "formation_error_rms_m",
        "max_deflection_m",
        "goal_error_m",
        "leader_time_to_goal_s",
        "drone_contacts",
        "obstacle_contacts",
        "formation_error_open_rms_m",
        "formation_error_max_outside_deflection_m",
        "formation_error_max_en_route_m",
        "formation_error_open_rms_en_route_m",
        "failed_drones",
        "max_setpoint_step_m",
    )
    out = {
        "scenario": entry.scenario.name,
        "file": str(entry.path),
        "type": entry.type,
        "run": run,
        "seed": [seed, index, run],
        "human_speed_m_s": entry.human_speed_m_s,
    }
    out.update({k: metrics.get(k) for k in keep})
    for counter in COUNTERS:
        out[counter] = int(metrics.get(counter) or 0)
    for duration in DURATIONS:
        out[duration] = float(metrics.get(duration) or 0.0)
    return out


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {
        "mean": float(np.mean(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
        "runs": len(values),
    }


def _class_stats(records: list[dict], key: str) -> dict[str, dict[str, float]]:
    values: dict[str, list[float]] = {}
    for rec in records:
        for cls, v in (rec.get(key) or {}).items():
            if v is not None:
                values.setdefault(cls, []).append(float(v))
    return {
        cls: {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v)), "runs": len(v)}
        for cls, v in sorted(values.items())
    }


def summarise(records: list[dict]) -> dict[str, object]:
    """Aggregate per-run records into the campaign summary (the layout of ``summary.json``)."""
    n = len(records)
    successes = sum(1 for r in records if r["success"])
    times = [r["time_to_goal_s"] for r in records if r.get("time_to_goal_s") is not None]
    by_type: dict[str, list[bool]] = {}
    for r in records:
        by_type.setdefault(r["type"] or r["scenario"], []).append(bool(r["success"]))
    failures: dict[str, int] = {}
    drone_reasons: dict[str, int] = {}
    by_speed: dict[float, list[bool]] = {}
    for r in records:
        if not r["success"]:
            failures[str(r["failure_reason"])] = failures.get(str(r["failure_reason"]), 0) + 1
        for d in r.get("failed_drones") or []:
            drone_reasons[str(d["reason"])] = drone_reasons.get(str(d["reason"]), 0) + 1
        if r.get("human_speed_m_s") is not None:
            by_speed.setdefault(float(r["human_speed_m_s"]), []).append(bool(r["success"]))
    return {
        "runs": n,
        "successes": successes,
        "success_rate": successes / n if n else 0.0,
        "collisions": int(sum(r.get("collisions") or 0 for r in records)),
        "runs_with_collision": sum(1 for r in records if (r.get("collisions") or 0) > 0),
        "failure_reasons": failures,
        "mean_time_to_goal_s": float(np.mean(times)) if times else None,
        "success_rate_by_type": {k: sum(v) / len(v) for k, v in sorted(by_type.items())},
        "follower_speed_near_m_s": _class_stats(records, "follower_speed_near_m_s"),
        "follower_speed_near_all_m_s": _class_stats(records, "follower_speed_near_all_m_s"),
        "follower_speed_passing_m_s": _class_stats(records, "follower_speed_passing_m_s"),
        "leader_speed_passing_m_s": _class_stats(records, "leader_speed_passing_m_s"),
        "follower_min_clearance_m": _class_stats(records, "follower_min_clearance_m"),
        "max_deflection_m": _class_stats(records, "max_deflection_m"),
        "leader_speed_near_m_s": _class_stats(records, "leader_speed_near_m_s"),
        "drone_contacts": int(sum(r.get("drone_contacts") or 0 for r in records)),
        "formation_error_rms_m": _stats(_present(records, "formation_error_rms_m")),
        "formation_error_open_rms_m": _stats(_present(records, "formation_error_open_rms_m")),
        "formation_error_max_outside_deflection_m": _stats(
            _present(records, "formation_error_max_outside_deflection_m")
        ),
        "formation_error_max_en_route_m": _stats(_present(records, "formation_error_max_en_route_m")),
        "formation_error_open_rms_en_route_m": _stats(
            _present(records, "formation_error_open_rms_en_route_m")
        ),
        "failed_drone_reasons": drone_reasons,
        **{counter: int(sum(r.get(counter) or 0 for r in records)) for counter in COUNTERS},
        **{duration: float(sum(r.get(duration) or 0.0 for r in records)) for duration in DURATIONS},
        "success_rate_by_human_speed": {f"{v:g}": sum(ok) / len(ok) for v, ok in sorted(by_speed.items())},
        "per_run": records,
    }


def _present(records: list[dict], key: str) -> list[float]:
    return [float(r[key]) for r in records if r.get(key) is not None]


def flight_folder_names(entries: Sequence[CampaignEntry]) -> list[str]:
    """One safe, distinct folder name per entry (see :func:`~impedance_diffusion.atomic_io.safe_name`)."""
    names: list[str] = []
    for i, entry in enumerate(entries):
        name = safe_name(entry.scenario.name, f"scenario{i}")
        if name in names:
            name = f"{name}-{i}"
        names.append(name)
    return names


def _finish(out: Path, records: list[dict], seed: int, runs: int, scenarios: int, interrupted: bool) -> dict:
    summary = summarise(records)
    summary["seed"] = seed
    summary["runs_per_scenario"] = runs
    summary["scenarios"] = scenarios
    summary["interrupted"] = interrupted
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "report.md", campaign_report(summary))
    return summary


def run_campaign(
    source: str | Path | Sequence[str | Path],
    runs: int,
    planner: Planner,
    out_dir: str | Path,
    seed: int = 0,
    parameters: ParameterSource | None = None,
    config: CampaignConfig | None = None,
    progress: bool = True,
    allow_outside_index: bool = False,
) -> dict[str, object]:
    """Fly every scenario of ``source`` ``runs`` times; write ``summary.json`` and ``report.md``.

    Args:
        source: index YAML, one scenario file, or a list of scenario files.
        runs: runs per scenario (the paper: 5).
        planner: global planner, run on each scenario by :func:`plan_on_scenario`.
        out_dir: output folder (created).
        seed: base seed; run k of scenario i uses ``default_rng([seed, i, k])``.
        parameters: impedance parameters; the packaged database (the paper's Table I) when None.
        config: campaign settings.
        progress: show a progress bar on stderr.
        allow_outside_index: accept index entries outside the index's folder.

    Returns:
        The summary (as written to ``summary.json``; ``"interrupted"`` is False).

    Raises:
        OutputError: ``out_dir`` cannot be written (checked before the first flight).
        Interrupted: Ctrl-C or SIGTERM; ``summary.json`` and ``report.md`` hold the runs finished so far
            (``"interrupted": true``), also in the exception's ``partial``.
    """
    check_int("run_campaign", "runs", runs, 1, MAX_CAMPAIGN_RUNS)
    check_int("run_campaign", "seed", seed, 0)
    config = config or CampaignConfig()
    if parameters is None:
        from impedance_diffusion.retrieval.database import default_parameter_table

        parameters = default_parameter_table()
    out = prepare_output_dir(out_dir, "campaign output folder")
    entries = load_campaign_entries(source, allow_outside_index)
    if config.human_speeds_m_s is not None:
        entries = human_speed_entries(entries, config.human_speeds_m_s)
    folders = flight_folder_names(entries)
    flight_cfg = replace(
        config.flight,
        start_jitter_m=config.start_jitter_m,
        simulator=replace(config.flight.simulator, pose_noise_m=config.pose_noise_m),
    )
    quiet_cfg = replace(flight_cfg, write_plots=False, write_animation=False)
    records: list[dict] = []
    bar = tqdm(total=len(entries) * runs, desc="campaign", disable=not progress, unit="flight")
    try:
        with sigterm_as_interrupt():
            for i, entry in enumerate(entries):
                path: np.ndarray | None = None
                for k in range(runs):
                    rng = np.random.default_rng([seed, i, k])
                    error = None
                    if path is None or config.plan_per_run:
                        try:
                            plan = plan_on_scenario(planner, entry.scenario)
                        except ImpedanceDiffusionError as exc:
                            logger.warning("planning failed for %s: %s", entry.scenario.name, exc)
                            path, error = None, "planning_failed"
                        else:
                            path = plan.path_m
                            if not plan.valid and not config.allow_invalid:
                                logger.warning(
                                    "plan for %s invalid, not flown: %s",
                                    entry.scenario.name,
                                    plan.failure_reason,
                                )
                                path, error = None, "invalid_plan"
                    metrics = None
                    if path is not None:
                        write = config.write_flights == "all" or (config.write_flights == "first" and k == 0)
                        flight_dir = path_inside(out, "flights", folders[i], f"run{k}") if write else None
                        cfg = flight_cfg if write else quiet_cfg
                        try:
                            metrics = fly(
                                entry.scenario,
                                path,
                                parameters,
                                cfg,
                                flight_dir,
                                rng,
                                replanner=replan_on_snapshot,
                            ).metrics
                        except OutputError:
                            raise
                        except ImpedanceDiffusionError as exc:  # a backend failure fails this run only
                            logger.warning("flight %s run %d failed: %s", entry.scenario.name, k, exc)
                            error = "flight_error"
                    records.append(_run_record(entry, i, k, seed, metrics, error))
                    bar.update(1)
    except KeyboardInterrupt as exc:
        bar.close()
        summary = _finish(out, records, seed, runs, len(entries), interrupted=True)
        logger.warning(
            "campaign interrupted after %d of %d runs: wrote %s and report.md",
            len(records),
            len(entries) * runs,
            out / "summary.json",
        )
        raise Interrupted(summary, "campaign interrupted") from exc
    bar.close()
    summary = _finish(out, records, seed, runs, len(entries), interrupted=False)
    logger.info(
        "campaign: %d/%d successful runs, %d collisions",
        summary["successes"],
        summary["runs"],
        summary["collisions"],
    )
    return summary


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _stats_text(stats: dict | None) -> str:
    return "-" if not stats else f"{stats['mean']:.3f} ({stats['max']:.3f})"


def campaign_report(summary: dict) -> str:
    """Markdown report of a campaign summary, beside the paper's execution results."""
    speeds = summary["follower_speed_near_m_s"]
    clear = summary["follower_min_clearance_m"]
    hard = [v["mean"] for c, v in speeds.items() if c != "human"]
    soft = speeds.get("human", {}).get("mean")
    passing = summary.get("follower_speed_passing_m_s") or {}
    hard_pass = [v["mean"] for c, v in passing.items() if c != "human"]
    soft_pass = passing.get("human", {}).get("mean")
    lines = [
        "# Flight campaign",
        "",
        f"{summary['scenarios']} scenarios x {summary['runs_per_scenario']} runs, "
        f"base seed {summary['seed']}.",
        "",
        "| | paper (P1, real Crazyflies) | ours (simulator) |",
        "|---|---|---|",
        f"| runs | {PAPER_RESULTS['runs']} | {summary['runs']} |",
        f"| success rate | {PAPER_RESULTS['success_rate']:.0%} | {summary['success_rate']:.0%} |",
        f"| collisions | none in flight | {summary['collisions']} in {summary['runs_with_collision']} runs |",
        "| follower speed near hard obstacles (m/s) | 1.0-1.2 | "
        + (f"{min(hard):.2f}-{max(hard):.2f} (class means)" if hard else "-")
        + " |",
        f"| follower speed near humans (m/s) | 0.6-1.0 | {_fmt(soft)} |",
        "| the same, passing (1 m from the start and the goal): hard / humans (m/s) | 1.0-1.2 / 0.6-1.0 | "
        + (f"{min(hard_pass):.2f}-{max(hard_pass):.2f}" if hard_pass else "-")
        + f" / {_fmt(soft_pass)} |",
        f"| mean time to goal (s) | - | {_fmt(summary['mean_time_to_goal_s'])} |",
        f"| drone-drone contacts | - | {summary.get('drone_contacts', 0)} |",
        "| formation error in open space, RMS mean (max) (m) | - | "
        + _stats_text(summary.get("formation_error_open_rms_m"))
        + " |",
        "| formation error outside deflection radii, largest mean (max) (m) | - | "
        + _stats_text(summary.get("formation_error_max_outside_deflection_m"))
        + " |",
        "| the same, en route (leader 1.5 m or more from the goal), largest mean (max) (m) | - | "
        + _stats_text(summary.get("formation_error_max_en_route_m"))
        + " |",
        "| formation error in open space en route, RMS mean (max) (m) | - | "
        + _stats_text(summary.get("formation_error_open_rms_en_route_m"))
        + " |",
        f"| yields (drone-seconds) / re-plans | - | {summary.get('yields', 0)} "
        f"({summary.get('yield_time_s', 0.0):.1f}) / {summary.get('replans', 0)} |",
        "",
        "Success is the whole swarm's: the leader at the goal and every follower in its formation slot, "
        "no contact.",
        "",
        "## Per obstacle class (followers)",
        "",
        "| class | speed inside deflection radius, mean (min-max) m/s | passing, mean m/s "
        "| min clearance, mean (min) m | runs |",
        "|---|---|---|---|---|",
    ]
    for cls in sorted(set(speeds) | set(clear)):
        s, c, pa = speeds.get(cls), clear.get(cls), passing.get(cls)
        s_txt = f"{s['mean']:.2f} ({s['min']:.2f}-{s['max']:.2f})" if s else "-"
        c_txt = f"{c['mean']:.3f} ({c['min']:.3f})" if c else "-"
        p_txt = f"{pa['mean']:.2f}" if pa else "-"
        lines.append(f"| {cls} | {s_txt} | {p_txt} | {c_txt} | {(c or s or {}).get('runs', 0)} |")
    lines += ["", "## Success by scenario type", "", "| type | success rate |", "|---|---|"]
    lines += [f"| {t} | {r:.0%} |" for t, r in summary["success_rate_by_type"].items()]
    if summary.get("success_rate_by_human_speed"):
        lines += [
            "",
            "## Success by walking speed of the humans",
            "",
            "| speed (m/s) | success rate |",
            "|---|---|",
        ]
        lines += [f"| {v} | {r:.0%} |" for v, r in summary["success_rate_by_human_speed"].items()]
    if summary["failure_reasons"]:
        lines += ["", "Failures: " + ", ".join(f"{k}: {v}" for k, v in summary["failure_reasons"].items())]
    lines += [
        "",
        "Clearance is the gap between a drone's body (radius 0.05 m) and the obstacle footprint.",
        "The paper's 8% failures were attributed to hardware and radio loss, which the simulator does not "
        "model unless pose dropout and latency are configured.",
        "",
    ]
    return "\n".join(lines)
