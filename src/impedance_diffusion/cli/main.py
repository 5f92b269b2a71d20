"""`impdiff`: the command line. A thin layer: parse arguments into configs, call the library, report.

Every error the package raises on purpose becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence

from impedance_diffusion.errors import ImpedanceDiffusionError

logger = logging.getLogger("impedance_diffusion")

Handler = Callable[[argparse.Namespace], int]


def _add_scenario_verbs(sub: argparse._SubParsersAction) -> None:
    from impedance_diffusion.cli import world as commands_world

    scenario = sub.add_parser("scenario", help="validate or render scenario files")
    verbs = scenario.add_subparsers(dest="scenario_verb", required=True)
    validate = verbs.add_parser("validate", help="validate scenario YAML files (exit 0, or 2 with the error)")
    validate.add_argument("files", nargs="+")
    validate.set_defaults(handler=commands_world.cmd_scenario_validate)
    render = verbs.add_parser("render", help="render a scenario's top view to PNG")
    render.add_argument("file")
    render.add_argument("--out", required=True, help="output PNG")
    render.add_argument("--size", type=int, default=64, help="image side in pixels (ortho camera)")
    render.add_argument("--camera", choices=("ortho", "pinhole"), default="ortho")
    render.set_defaults(handler=commands_world.cmd_scenario_render)

    data = sub.add_parser("data", help="generate training data")
    data_verbs = data.add_subparsers(dest="data_verb", required=True)
    gen = data_verbs.add_parser("generate", help="write sharded samples (resumable, deterministic)")
    gen.add_argument("--kind", choices=("topview",), default="topview")
    gen.add_argument("--split", choices=("train", "val", "test", "all"), default="all")
    gen.add_argument("--n", type=int, default=None, help="samples (default: the paper's split size)")
    gen.add_argument("--out", required=True)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--workers", type=int, default=2)
    gen.add_argument("--shard-size", type=int, default=250)
    gen.set_defaults(handler=commands_world.cmd_data_generate)


def _add_plan_verb(sub: argparse._SubParsersAction) -> None:
    from impedance_diffusion.cli import plan as commands_plan

    plan = sub.add_parser("plan", help="plan a global path (A* or the diffusion planner)")
    source = plan.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", help="scenario YAML")
    source.add_argument("--image", help="top-view image (diffusion planner only)")
    plan.add_argument("--start", help="start pixel u,v (with --image)")
    plan.add_argument("--goal", help="goal pixel u,v (with --image)")
    plan.add_argument("--camera", help="with --image: 'ortho:WIDTH_M,HEIGHT_M' to also write metres")
    plan.add_argument("--planner", choices=("astar", "diffusion"), default="astar")
    plan.add_argument("--out", required=True, help="output folder")
    commands_plan.add_diffusion_arguments(plan)
    plan.set_defaults(handler=commands_plan.cmd_plan)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (verbs are registered by the modules that implement them)."""
    parser = argparse.ArgumentParser(
        prog="impdiff",
        description="ImpedanceDiffusion: plan and fly drone-swarm missions from a single top-view image.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    _add_scenario_verbs(sub)
    _add_plan_verb(sub)
    for register in _optional_verbs():
        register(sub)
    return parser


def _optional_verbs() -> list[Callable[[argparse._SubParsersAction], None]]:
    from impedance_diffusion.cli import demo, eval, fly, rag, train

    return [train.register, eval.register, fly.register, rag.register, demo.register]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s"
    )
    for noisy in ("faiss", "faiss.loader", "sentence_transformers"):
        logging.getLogger(noisy).setLevel(logging.DEBUG if args.verbose else logging.WARNING)
    try:
        return int(args.handler(args) or 0)
    except ImpedanceDiffusionError as exc:
        print(f"impdiff: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("impdiff: interrupted", file=sys.stderr)
        return 130


def print_json(obj: object) -> None:
    """Print ``obj`` as indented JSON on stdout."""
    print(json.dumps(obj, indent=2, sort_keys=True))


if __name__ == "__main__":
    sys.exit(main())
