"""The evaluation verbs: `impdiff eval planner`, `impdiff eval rag`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_file, write_json_atomic
from impedance_diffusion.cli.common import (
    add_database_arguments,
    add_diffusion_arguments,
    add_json_flag,
    add_planner_argument,
    add_reader_arguments,
    emit_result,
    load_diffusion_planner,
    make_retriever,
    make_scene_reader,
)
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.evaluation.interrupts import Interrupted


def register(sub: argparse._SubParsersAction) -> None:
    """Register `eval` (planner, rag)."""
    evaluate = sub.add_parser("eval", help="evaluate planners, retrieval or perception")
    verbs = evaluate.add_subparsers(dest="eval_verb", required=True, metavar="VERB")

    planner = verbs.add_parser(
        "planner", help="planner metrics on a split, the paper's scenarios or MovingAI"
    )
    add_planner_argument(planner)
    planner.add_argument("--data", help="generated data folder (with --split)")
    planner.add_argument("--split", default="test", help="split of --data")
    planner.add_argument("--n", type=int, default=None, help="first N samples of the split (default: all)")
    planner.add_argument("--scenarios", help="scenario folder (e.g. scenarios/paper): prints Table III")
    planner.add_argument("--movingai", help="benchmarks folder holding movingai/ (64x64 crops)")
    planner.add_argument("--crops-per-map", type=int, default=10, help="MovingAI crops per map")
    planner.add_argument("--batch-size", type=int, default=16, help="diffusion queries per batch")
    _add_out_file(planner)
    add_json_flag(planner)
    add_diffusion_arguments(planner)
    planner.set_defaults(handler=cmd_eval_planner)

    rag = verbs.add_parser("rag", help="VLM-RAG accuracy: paper configurations, query set, detector")
    rag.add_argument(
        "--scenarios", default=None, help="scenario folder (default: the paper's, shipped with the package)"
    )
    rag.add_argument("--detector-scenes", type=int, default=300, help="held-out renders for detector F1")
    rag.add_argument(
        "--allow-outside-index", action="store_true", help="accept index entries outside the index's folder"
    )
    _add_out_file(rag)
    add_json_flag(rag)
    add_reader_arguments(rag)
    add_database_arguments(rag)
    rag.set_defaults(handler=cmd_eval_rag)


def _add_out_file(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, help="write the full result to this JSON file (default: none)")


def _check_out(args: argparse.Namespace) -> None:
    """Refuse an unwritable ``--out`` before any case is loaded or model built."""
    if args.out:
        prepare_output_file(args.out, "--out file")


@contextmanager
def _keep_partial(args: argparse.Namespace) -> Iterator[None]:
    """On an interrupt, write the evaluation's partial result (marked interrupted) to ``--out``, re-raise."""
    try:
        yield
    except Interrupted as exc:
        if args.out:
            write_json_atomic(Path(args.out), exc.partial)
            print(f"impdiff: wrote the partial result to {args.out}", file=sys.stderr)
        raise


def _report(args: argparse.Namespace, result: dict, text: str) -> None:
    if args.out:
        write_json_atomic(Path(args.out), result)
    emit_result(args, result, text)


def cmd_eval_planner(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.planner_cases import (
        cases_from_movingai,
        cases_from_scenarios,
        cases_from_split,
    )
    from impedance_diffusion.evaluation.planner_eval import evaluate_planner, table_iii

    _check_out(args)
    sources = [s for s in (args.data, args.scenarios, args.movingai) if s]
    if len(sources) != 1:
        raise ConfigError("eval planner: give exactly one of --data, --scenarios, --movingai")
    if args.data:
        cases = cases_from_split(args.data, args.split, args.n)
    elif args.scenarios:
        cases = cases_from_scenarios(args.scenarios)
    else:
        cases = cases_from_movingai(args.movingai, args.crops_per_map)
    planner = load_diffusion_planner(args) if args.planner == "diffusion" else None
    with _keep_partial(args):
        result = evaluate_planner(args.planner, cases, planner, batch_size=args.batch_size)
    if planner is not None:
        result["sampler"] = {
            "scheduler": planner.sampler.scheduler,
            "num_steps": planner.sampler.num_steps,
            "num_candidates": planner.sampler.num_candidates,
            "checkpoint": args.checkpoint,
        }
    text = json.dumps(result["aggregate"], indent=2)
    if args.scenarios:
        result["table_iii"] = table_iii(result)
        text = f"{result['table_iii']}\n{text}"
    _report(args, result, text)
    return 0


def cmd_eval_rag(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.rag_eval import evaluate_rag

    _check_out(args)
    reader, retriever = make_scene_reader(args), make_retriever(args)
    with _keep_partial(args):
        result = evaluate_rag(
            reader,
            retriever,
            args.scenarios,
            args.detector_scenes,
            detector=args.reader == "default",
            allow_outside_index=args.allow_outside_index,
        )
    text = json.dumps({k: v for k, v in result.items() if not isinstance(v, list | dict)}, indent=2)
    _report(args, result, text)
    return 0
