"""CLI handlers of `impdiff eval planner` (and the other evaluation verbs registered beside it)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    from impedance_diffusion.cli.plan import add_diffusion_arguments

    evaluate = sub.add_parser("eval", help="evaluate planners, retrieval or perception")
    verbs = evaluate.add_subparsers(dest="eval_verb", required=True)
    planner = verbs.add_parser(
        "planner", help="planner metrics on a split, the paper's scenarios or MovingAI"
    )
    planner.add_argument("--planner", choices=("astar", "diffusion"), default="diffusion")
    planner.add_argument("--data", help="generated data folder (with --split)")
    planner.add_argument("--split", default="test")
    planner.add_argument("--n", type=int, default=None, help="first N samples of the split")
    planner.add_argument("--scenarios", help="scenario folder (e.g. scenarios/paper): prints Table III")
    planner.add_argument("--movingai", help="benchmarks folder holding movingai/ (64x64 crops)")
    planner.add_argument("--crops-per-map", type=int, default=10)
    planner.add_argument("--batch-size", type=int, default=16)
    planner.add_argument("--json", required=True, help="output JSON")
    add_diffusion_arguments(planner)
    planner.set_defaults(handler=cmd_eval_planner)
    for extra in _extra_eval_verbs():
        extra(verbs)


def _extra_eval_verbs():
    try:
        from impedance_diffusion.cli.rag import register_eval
    except ImportError:
        return []
    return [register_eval]


def cmd_eval_planner(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.planner_cases import (
        cases_from_movingai,
        cases_from_scenarios,
        cases_from_split,
    )
    from impedance_diffusion.evaluation.planner_eval import evaluate_planner, table_iii

    sources = [s for s in (args.data, args.scenarios, args.movingai) if s]
    if len(sources) != 1:
        raise ConfigError("eval planner: give exactly one of --data, --scenarios, --movingai")
    if args.data:
        cases = cases_from_split(args.data, args.split, args.n)
    elif args.scenarios:
        cases = cases_from_scenarios(args.scenarios)
    else:
        cases = cases_from_movingai(args.movingai, args.crops_per_map)
    planner = None
    if args.planner == "diffusion":
        from impedance_diffusion.cli.plan import load_diffusion_planner

        planner = load_diffusion_planner(args)
    result = evaluate_planner(args.planner, cases, planner, batch_size=args.batch_size)
    if planner is not None:
        result["sampler"] = {
            "scheduler": planner.sampler.scheduler,
            "num_steps": planner.sampler.num_steps,
            "num_candidates": planner.sampler.num_candidates,
            "checkpoint": args.checkpoint,
        }
    if args.scenarios:
        result["table_iii"] = table_iii(result)
        print(result["table_iii"])
    write_json_atomic(Path(args.json), result)
    print(json.dumps(result["aggregate"], indent=2))
    return 0
