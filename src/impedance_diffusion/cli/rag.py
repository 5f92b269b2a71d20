"""The semantic verbs: `impdiff rag build|query`, `impdiff perceive` (`impdiff eval rag` is in cli/eval.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_dir, prepare_output_file
from impedance_diffusion.cli.common import (
    add_background_argument,
    add_database_arguments,
    add_json_flag,
    add_reader_arguments,
    emit_result,
    image_camera_and_arena,
    make_retriever,
    make_scene_reader,
    parse_pair,
    read_background,
    read_image,
)
from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, InputError, OutputError


def register(sub: argparse._SubParsersAction) -> None:
    """Register `rag` (build, query) and `perceive`."""
    rag = sub.add_parser("rag", help="the impedance database retrieval (Sentence-BERT + FAISS)")
    verbs = rag.add_subparsers(dest="rag_verb", required=True, metavar="VERB")
    build = verbs.add_parser("build", help="(re)build the FAISS index of the database")
    add_database_arguments(build)
    add_json_flag(build)
    build.set_defaults(handler=cmd_rag_build)
    query = verbs.add_parser("query", help="rank database entries for one or more texts")
    query.add_argument("texts", nargs="+", help="obstacle descriptions")
    query.add_argument("--k", type=int, default=3, help="entries returned per text")
    add_json_flag(query)
    add_database_arguments(query)
    query.set_defaults(handler=cmd_rag_query)

    perceive = sub.add_parser("perceive", help="identify obstacles in an image and retrieve their parameters")
    source = perceive.add_mutually_exclusive_group(required=True)
    source.add_argument("--image", help="top-view image")
    source.add_argument("--scenario", help="scenario YAML (its render is perceived, obstacles associated)")
    perceive.add_argument(
        "--camera",
        help="with --image: the camera that took it, as `impdiff run` takes it (docs/cameras.md): the world "
        "`run` perceives from the same --camera and --arena, obstacles with footprints in metres",
    )
    perceive.add_argument("--arena", default=None, help="arena 'W_M,H_M' (default: the camera spec's)")
    world = perceive.add_argument_group("perceived world (--image with --camera)")
    add_background_argument(world)
    world.add_argument(
        "--scenario-out",
        default=None,
        help="write the perceived obstacles (classes, footprints, unknown obstacles) as a scenario YAML",
    )
    world.add_argument(
        "--start", default=None, help="mission start 'X_M,Y_M' (default: a free point on the left)"
    )
    world.add_argument(
        "--goal", default=None, help="mission goal 'X_M,Y_M' (default: a free point on the right)"
    )
    add_json_flag(perceive)
    add_reader_arguments(perceive)
    add_database_arguments(perceive)
    perceive.set_defaults(handler=cmd_perceive)


def cmd_rag_build(args: argparse.Namespace) -> int:
    from impedance_diffusion.retrieval.database import load_database
    from impedance_diffusion.retrieval.embedder import SentenceEmbedder
    from impedance_diffusion.retrieval.index import default_cache_dir, load_or_build_index

    folder = str(args.index_dir or default_cache_dir())
    database = load_database(args.database)
    prepare_output_dir(folder, "index folder", private=True)  # before the embedding model is loaded
    index = load_or_build_index(database, SentenceEmbedder(), folder, rebuild=True)
    if "index_sha256" not in index.metadata:  # set by a successful save only
        raise OutputError(f"{folder}: the index was built but not saved there (see the warning above)")
    emit_result(
        args,
        {"entries": len(index), "database_version": database.version, "index_dir": folder},
        f"built {len(index)} entries (database version {database.version}) in {folder}",
    )
    return 0


def cmd_rag_query(args: argparse.Namespace) -> int:
    if args.k < 1:
        raise ConfigError(f"--k = {args.k}: must be >= 1")
    retriever = make_retriever(args)
    ranked = retriever.query(list(args.texts), k=args.k)
    results = [
        {
            "query": text,
            "results": [
                {"class": h.class_name, "score": round(float(h.score), 4), "text": h.text} for h in hits
            ],
        }
        for text, hits in zip(args.texts, ranked, strict=True)
    ]
    lines = []
    for item in results:
        lines.append(item["query"])
        lines.extend(f"  {hit['score']:.3f}  {hit['class']:<10} {hit['text']}" for hit in item["results"])
    emit_result(args, results, "\n".join(lines))
    return 0


def cmd_perceive_world(args: argparse.Namespace) -> int:
    """`impdiff perceive --image IMG --camera SPEC [--scenario-out scene.yaml]`: the perceived world.

    The camera and the arena are read as `impdiff run` reads them and the world is perceived by the function
    `run` uses (:func:`impedance_diffusion.pipeline.perceive_image_world`): the same flags, the same world.
    With ``--scenario-out`` it is also written as a scenario, validated first; one that would not load is
    refused with the reason and nothing is written.
    """
    from impedance_diffusion.pipeline import MissionConfig, perceive_image_world
    from impedance_diffusion.semantics.world import default_mission_points
    from impedance_diffusion.world.scenario_io import parse_scenario, save_scenario, scenario_to_dict

    if args.image is None or args.camera is None:
        raise ConfigError(
            "--scenario-out and --background need --image and --camera (the obstacles are placed in metres)"
        )
    if args.scenario_out is None and (args.start is not None or args.goal is not None):
        raise ConfigError("--start/--goal go with --scenario-out (the written scenario's mission)")
    if args.scenario_out is not None:
        prepare_output_file(args.scenario_out, "scenario file")
    image = read_image(args.image)
    background = read_background(args.background, image, args.image)
    camera, arena = image_camera_and_arena(args.camera, image, args.arena)
    world = perceive_image_world(
        image,
        camera,
        arena,
        MissionConfig(reader=args.reader, footprints=args.footprints),
        make_scene_reader(args),
        make_retriever(args),
        background=background,
    )
    result = world.to_dict() | {"arena_m": [arena.width_m, arena.height_m]}
    lines = [
        f"{o['name']:<14} {o['class']:<10} ({o['x_m']:.2f}, {o['y_m']:.2f}) m  "
        f"radius {o['bounding_radius_m']:.2f} m  confidence {o['confidence']:.2f}"
        for o in result["obstacles"]
    ]
    if args.scenario_out is not None:
        start, goal = parse_pair(args.start, "--start"), parse_pair(args.goal, "--goal")
        if start is None or goal is None:
            free_start, free_goal = default_mission_points(world.obstacles, arena)
            start, goal = start or free_start, goal or free_goal
        scenario = world.to_scenario(arena, start, goal, name=Path(args.scenario_out).stem)
        try:
            parse_scenario(scenario_to_dict(scenario), str(args.scenario_out))
        except ImpedanceDiffusionError as exc:
            raise InputError(f"the perceived world makes no valid scenario, not written: {exc}") from None
        save_scenario(scenario, args.scenario_out)
        result |= {"scenario": str(args.scenario_out), "start_m": list(start), "goal_m": list(goal)}
        lines.append(f"wrote {args.scenario_out}")
    emit_result(args, result, "\n".join(lines))
    return 0


def cmd_perceive(args: argparse.Namespace) -> int:
    from impedance_diffusion.semantics.perceive import perceive

    world_options = (args.scenario_out, args.background)
    if any(o is not None for o in world_options) or (args.image is not None and args.camera is not None):
        return cmd_perceive_world(args)
    unused = [f"--{name}" for name in ("arena", "start", "goal") if getattr(args, name) is not None]
    if args.scenario is not None and args.camera is not None:
        unused.insert(0, "--camera")
    if unused:
        raise ConfigError(
            f"{', '.join(unused)}: unused here (--start/--goal go with --scenario-out, --camera and --arena "
            "with --image)"
        )
    reader = make_scene_reader(args)
    obstacles = ()
    if args.scenario:
        from impedance_diffusion.pipeline import DEFAULT_PERCEPTION_IMAGE_PX
        from impedance_diffusion.planning.scenario_planning import scenario_camera
        from impedance_diffusion.world.render import render_topview
        from impedance_diffusion.world.scenario_io import load_scenario

        scenario = load_scenario(args.scenario)
        camera = scenario_camera(scenario, DEFAULT_PERCEPTION_IMAGE_PX)
        image = render_topview(scenario, camera)
        obstacles = scenario.obstacles
        to_metres = camera.pixels_to_metres
    else:
        image, to_metres = read_image(args.image), None
    result = perceive(image, reader, make_retriever(args), to_metres, obstacles).to_dict()
    lines = []
    for obj in result["objects"]:
        where = (
            f"({obj['x_m']:.2f}, {obj['y_m']:.2f}) m"
            if obj["x_m"] is not None
            else f"({obj['u_px']:.1f}, {obj['v_px']:.1f}) px"
        )
        lines.append(f"{obj['class']:<10} {where}  confidence {obj['confidence']:.2f}")
    emit_result(args, result, "\n".join(lines))
    return 0
