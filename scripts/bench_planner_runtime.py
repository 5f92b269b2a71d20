"""Single-query latency of the diffusion planner's runtime options side by side with A*, in one run.

Every case is planned by every option in turn (interleaved, so a busy machine loads all options alike), one
query at a time (no batching), with the case's occupancy estimate as ``impdiff eval planner`` gives it. The
quality metrics of each option come from the same plans.

Usage:
    PYTHONPATH=... python scripts/bench_planner_runtime.py --out runs/bench_runtime [--repeats 2]

Writes ``OUT/results.json`` and prints a Markdown table (docs/benchmarks.md, "Single-query latency").
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.evaluation.planner_cases import cases_from_scenarios
from impedance_diffusion.evaluation.planner_eval import _estimate, _score
from impedance_diffusion.planning.astar import AStarPlanner
from impedance_diffusion.planning.diffusion.config import SamplerConfig
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.diffusion.runtime import (
    RuntimeConfig,
    apply_threads,
    onnx_runtime_available,
)

# name: (scheduler steps, candidates, backend, threads, channels_last[, steps of the retry rounds])
OPTIONS = {
    "onnx_ddim4r10_k2_t2": (4, 2, "onnx", 2, False, 10),
    "onnx_ddim4r10_k2_t1": (4, 2, "onnx", 1, False, 10),
    "torch_ddim4r10_k2_t2": (4, 2, "torch", 2, False, 10),
    "torch_ddim10_k2_t2": (10, 2, "torch", 2, False),
    "torch_ddim10_k2_t1": (10, 2, "torch", 1, False),
    "torch_cl_ddim10_k2_t2": (10, 2, "torch", 2, True),
    "torch_ddim6_k2_t1": (6, 2, "torch", 1, False),
    "onnx_ddim10_k2_t2": (10, 2, "onnx", 2, False),
    "onnx_ddim10_k2_t1": (10, 2, "onnx", 1, False),
    "onnx_ddim8_k2_t2": (8, 2, "onnx", 2, False),
    "onnx_ddim6_k2_t2": (6, 2, "onnx", 2, False),
    "onnx_ddim6_k2_t1": (6, 2, "onnx", 1, False),
    "onnx_ddim4_k2_t2": (4, 2, "onnx", 2, False),
}
KEYS = (
    "generation_rate",
    "invalid_share",
    "collision_ratio",
    "collision_free_rate",
    "goal_error_m",
    "length_ratio_astar",
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoint", default=str(TOPVIEW_CHECKPOINT))
    parser.add_argument(
        "--scenarios", default=str(Path(__file__).resolve().parents[1] / "scenarios" / "paper")
    )
    parser.add_argument("--options", default=",".join(OPTIONS))
    parser.add_argument("--repeats", type=int, default=1, help="passes over the cases (latencies pooled)")
    parser.add_argument("--out", default="runs/bench_runtime")
    args = parser.parse_args()
    names = [n for n in args.options.split(",") if OPTIONS[n][2] != "onnx" or onnx_runtime_available()]
    cases = cases_from_scenarios(args.scenarios)
    planners = {}
    for name in names:
        steps, k, backend, threads, cl, *retry = OPTIONS[name]
        sampler = SamplerConfig(
            scheduler="ddim", num_steps=steps, num_candidates=k, retry_num_steps=retry[0] if retry else None
        )
        runtime = RuntimeConfig(threads=threads, backend=backend, channels_last=cl)
        planners[name] = DiffusionPlanner.from_pretrained(args.checkpoint, sampler=sampler, runtime=runtime)
    astar = AStarPlanner()
    wall = {name: [] for name in [*names, "astar"]}
    plans = {name: [] for name in names}
    for rep in range(args.repeats):
        for case in cases:
            t0 = time.perf_counter()
            astar.plan_on_grid(case.occupancy, case.start_px, case.goal_px)
            wall["astar"].append((time.perf_counter() - t0) * 1000)
            for name in names:
                apply_threads(OPTIONS[name][3])
                t0 = time.perf_counter()
                plan = planners[name].plan_batch(
                    [case.image], [case.start_px], [case.goal_px], [_estimate(case)]
                )[0]
                wall[name].append((time.perf_counter() - t0) * 1000)
                if rep == 0:
                    plans[name].append(plan)
    out = {
        "machine": f"{platform.platform()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f} at the end",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "cases": len(cases),
        "repeats": args.repeats,
        "options": {},
    }
    astar_ms = float(np.median(wall["astar"]))
    lines = [
        "| option | ms median | ms p90 | x A* | " + " | ".join(KEYS) + " |",
        "|---" * (len(KEYS) + 4) + "|",
    ]
    lines.append(f"| A* | {astar_ms:.1f} | {np.percentile(wall['astar'], 90):.1f} | 1 |" + " |" * len(KEYS))
    for name in names:
        agg = _score("diffusion", cases, plans[name])["aggregate"]
        med = float(np.median(wall[name]))
        out["options"][name] = {
            "ms_median": med,
            "ms_p90": float(np.percentile(wall[name], 90)),
            "ratio_astar": med / astar_ms,
            "aggregate": agg,
        }
        cells = [f"{agg.get(k):.3f}" if isinstance(agg.get(k), float) else str(agg.get(k)) for k in KEYS]
        p90 = np.percentile(wall[name], 90)
        lines.append(f"| {name} | {med:.0f} | {p90:.0f} | {med / astar_ms:.0f} | " + " | ".join(cells) + " |")
    out["astar_ms_median"] = astar_ms
    write_json_atomic(Path(args.out) / "results.json", out)
    print(out["machine"], out["date"])
    print("\n".join(lines))


if __name__ == "__main__":
    main()
