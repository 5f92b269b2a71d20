"""The evaluation verbs: `impdiff eval planner`, `impdiff eval rag`, `impdiff eval perception`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_file, write_json_atomic
from impedance_diffusion.cli.common import (
    PLANNERS_WITH_FPV,
    add_database_arguments,
    add_diffusion_arguments,
    add_json_flag,
    add_planner_argument,
    add_reader_arguments,
    emit_result,
    load_diffusion_planner,
    make_retriever,
    make_scene_reader,
    refuse_diffusion_options,
)
from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.evaluation.interrupts import Interrupted
from impedance_diffusion.planning.benchmarks import require_benchmarks_dir


def register(sub: argparse._SubParsersAction) -> None:
    """Register `eval` (planner, rag, perception)."""
    evaluate = sub.add_parser("eval", help="evaluate planners, retrieval or perception")
    verbs = evaluate.add_subparsers(dest="eval_verb", required=True, metavar="VERB")

    planner = verbs.add_parser(
        "planner", help="planner metrics on a split, the paper's scenarios or MovingAI"
    )
    add_planner_argument(planner, PLANNERS_WITH_FPV)
    planner.add_argument("--data", help="generated data folder (with --split)")
    planner.add_argument("--split", default="test", help="split of --data")
    planner.add_argument(
        "--allow-outside-index", action="store_true", help="accept index entries outside the index's folder"
    )
    planner.add_argument("--n", type=int, default=None, help="first N samples of the split (default: all)")
    planner.add_argument("--scenarios", help="scenario folder (e.g. scenarios/paper): prints Table III")
    planner.add_argument(
        "--movingai",
        help="benchmarks folder holding movingai/, or any folder of .map files (crops of --crop-px cells)",
    )
    planner.add_argument(
        "--pairs-per-map",
        "--crops-per-map",
        dest="pairs_per_map",
        type=int,
        default=10,
        help="MovingAI cases per map: .scen rows when the map has a .scen, random pairs otherwise",
    )
    planner.add_argument("--cell-m", type=float, default=0.1, help="MovingAI grid cell side, metres")
    planner.add_argument(
        "--crop-px", type=int, default=None, help="MovingAI crop side in cells (default: the data set's, 64)"
    )
    planner.add_argument("--batch-size", type=int, default=16, help="diffusion queries per batch")
    planner.add_argument(
        "--no-occupancy",
        action="store_true",
        help="do not give the diffusion planner the cases' occupancy (validity from its probability only)",
    )
    planner.add_argument(
        "--images-out",
        default=None,
        help="write each case's image as IMAGES_OUT/<image id>.png (to re-plan a case with impdiff plan)",
    )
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

    perception = verbs.add_parser(
        "perception", help="perception against annotated photographs: recall, classes, centres, footprints"
    )
    perception.add_argument("--images", required=True, help="folder of the annotated images")
    perception.add_argument(
        "--annotations", required=True, help="annotation JSON (footprint polygons, classes)"
    )
    perception.add_argument(
        "--camera",
        default=None,
        help="the camera of every image (docs/cameras.md; default: each annotation's, else a nominal top view "
        "and centre errors in pixels)",
    )
    perception.add_argument(
        "--perception",
        default=None,
        help="score this annotation-format file as the perception instead of running the reader",
    )
    _add_out_file(perception)
    add_json_flag(perception)
    add_reader_arguments(perception)
    add_database_arguments(perception)
    perception.set_defaults(handler=cmd_eval_perception)


def _add_out_file(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, help="write the full result to this JSON file (default: none)")


def _check_out(args: argparse.Namespace) -> None:
    """Refuse an unwritable ``--out`` before any case is loaded or model built."""
    if args.out is not None:
        prepare_output_file(args.out, "--out file")


@contextmanager
def _keep_partial(args: argparse.Namespace) -> Iterator[None]:
    """On an interrupt, write the evaluation's partial result (marked interrupted) to ``--out``, re-raise."""
    try:
        yield
    except Interrupted as exc:
        if args.out is not None:
            write_json_atomic(Path(args.out), exc.partial)
            print(f"impdiff: wrote the partial result to {args.out}", file=sys.stderr)
        raise


def _report(args: argparse.Namespace, result: dict, text: str) -> None:
    if args.out is not None:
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
    if args.planner == "fpv" and args.movingai:
        raise ConfigError("eval planner --planner fpv: MovingAI grids have no 3-D scene to render views from")
    if args.data:
        cases = cases_from_split(args.data, args.split, args.n)
    elif args.scenarios:
        cases = cases_from_scenarios(args.scenarios, args.allow_outside_index)
    else:
        seed = 0 if args.sampler_seed is None else args.sampler_seed  # --seed also draws the pairs
        if (
            args.planner == "astar"
        ):  # A*'s only use of --seed: it is not left for the diffusion check to refuse
            args.sampler_seed = None
        cases = cases_from_movingai(
            require_benchmarks_dir(args.movingai), args.pairs_per_map, seed, args.cell_m, crop_px=args.crop_px
        )
    if not cases:
        raise InputError("eval planner: no evaluation cases in the given folder")
    if args.images_out is not None:
        _write_case_images(args.images_out, cases)
    planner = _eval_planner(args)
    with _keep_partial(args):
        result = evaluate_planner(
            args.planner, cases, planner, batch_size=args.batch_size, use_occupancy=not args.no_occupancy
        )
    if planner is not None:
        result["sampler"] = {
            "scheduler": planner.sampler.scheduler,
            "num_steps": planner.sampler.num_steps,
            "retry_num_steps": planner.sampler.for_retries().num_steps,
            "num_candidates": planner.sampler.num_candidates,
            "seed": planner.sampler.seed,
            "checkpoint": str(_checkpoint_used(args)),
        }
        result["validity"] = {
            "min_probability": planner.validity.min_probability,
            "max_candidates": planner.validity.max_candidates,
            "fallback": planner.validity.fallback,
            "occupancy": not args.no_occupancy,
        }
    text = json.dumps(result["aggregate"], indent=2)
    if args.scenarios:
        result["table_iii"] = table_iii(result)
        text = f"{result['table_iii']}\n{text}"
    _report(args, result, text)
    return 0


def _eval_planner(args: argparse.Namespace):
    """The loaded planner of ``--planner``: the diffusion planner, the two-stage FPV planner, or None (A*)."""
    if args.planner == "diffusion":
        return load_diffusion_planner(args)
    if args.planner == "fpv":
        from impedance_diffusion.cli.common import make_cli_planner

        return make_cli_planner(args)
    refuse_diffusion_options(args)
    return None


def _checkpoint_used(args: argparse.Namespace):
    if args.planner == "fpv":
        from impedance_diffusion.cli.common import fpv_checkpoint

        return fpv_checkpoint(args)
    from impedance_diffusion.cli.common import topview_checkpoint

    return topview_checkpoint(args)


def _write_case_images(folder: str, cases) -> None:
    """Each distinct case image as ``<folder>/<image id>.png`` (ids made file-safe), the folder replaced whole."""
    from impedance_diffusion.atomic_io import safe_name, staged_output_dir
    from impedance_diffusion.cli.common import save_png

    with staged_output_dir(folder, "--images-out folder", "eval planner") as out:
        for case in cases:
            save_png(str(out / f"{safe_name(case.image_id or case.name, 'case')}.png"), case.image)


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


def cmd_eval_perception(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.perception_annotations import load_annotations
    from impedance_diffusion.evaluation.perception_eval import annotation_perception, evaluate_perception

    _check_out(args)
    annotations = load_annotations(args.annotations)
    if args.perception is not None:
        perceive = annotation_perception(load_annotations(args.perception))
        source = f"annotations {args.perception}"
    else:
        perceive = _reader_perception(args)
        source = f"reader {args.reader}"
    result = evaluate_perception(args.images, annotations, perceive, args.camera)
    result["perception"] = source
    result["camera"] = args.camera
    overall = result["overall"]
    lines = [
        f"{len(result['images'])} images, perception: {source}, centre errors in {result['centre_error_unit']}"
    ]
    lines += [f"{'class':<10} true  perc  recall  precision  class_acc  centre_err  coverage  uncovered"]
    for name, block in [("all", overall), *result["per_class"].items()]:
        cells = [
            f"{name:<10}",
            f"{block['true']:>4}",
            f"{block['perceived']:>5}",
            *(
                _cell(block[key], width)
                for key, width in (
                    ("recall", 7),
                    ("precision", 10),
                    ("class_accuracy", 10),
                    ("centre_error_mean", 11),
                    ("footprint_coverage_mean", 9),
                )
            ),
            f"{block['uncovered']:>10}",
        ]
        lines.append(" ".join(cells))
    lines.append(f"false obstacles on free floor: {_cell(overall['false_floor_share'], 0).strip()}")
    _report(args, result, "\n".join(lines))
    return 0


def _reader_perception(args: argparse.Namespace):
    """``(image, camera, arena, annotation) -> obstacles``: the world `impdiff run` perceives, with ``--reader``."""
    from impedance_diffusion.pipeline import MissionConfig, perceive_image_world

    config, reader, retriever = (
        MissionConfig(reader=args.reader, footprints=args.footprints),
        make_scene_reader(args),
        make_retriever(args),
    )

    def perceive(image, camera, arena, annotation):
        return list(perceive_image_world(image, camera, arena, config, reader, retriever).obstacles)

    return perceive


def _cell(value, width: int) -> str:
    return f"{'-' if value is None else f'{value:.3f}':>{width}}"
