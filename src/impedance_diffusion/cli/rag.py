"""CLI handlers of the semantic verbs: `impdiff rag build|query`, `impdiff perceive`, `impdiff eval rag`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.perception.readers import READER_NAMES, ReaderOptions, make_reader


def _add_database_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--database", default=None, help="impedance database YAML (extends the shipped one)")
    parser.add_argument(
        "--index-dir", default=None, help="index cache folder (default: $IMPDIFF_CACHE_DIR/rag)"
    )


def register(sub: argparse._SubParsersAction) -> None:
    rag = sub.add_parser("rag", help="the impedance database retrieval (Sentence-BERT + FAISS)")
    verbs = rag.add_subparsers(dest="rag_verb", required=True)
    build = verbs.add_parser("build", help="(re)build the FAISS index of the database")
    _add_database_arguments(build)
    build.set_defaults(handler=cmd_rag_build)
    query = verbs.add_parser("query", help="rank database entries for one or more texts")
    query.add_argument("texts", nargs="+")
    query.add_argument("--k", type=int, default=3)
    query.add_argument("--json", action="store_true", help="print JSON")
    _add_database_arguments(query)
    query.set_defaults(handler=cmd_rag_query)

    perceive = sub.add_parser("perceive", help="identify obstacles in an image and retrieve their parameters")
    source = perceive.add_mutually_exclusive_group(required=True)
    source.add_argument("--image", help="top-view image")
    source.add_argument("--scenario", help="scenario YAML (its render is perceived, obstacles associated)")
    perceive.add_argument("--camera", help="with --image: 'ortho:WIDTH_M,HEIGHT_M' for metric positions")
    perceive.add_argument("--reader", choices=READER_NAMES, default="default")
    perceive.add_argument("--json", action="store_true", help="print JSON")
    add_reader_arguments(perceive)
    _add_database_arguments(perceive)
    perceive.set_defaults(handler=cmd_perceive)


def add_reader_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("VLM readers (molmo, openai)")
    group.add_argument("--model-id", default=None, help="molmo: model id or local folder")
    group.add_argument("--revision", default=None, help="molmo: pinned 40-hex commit of the remote code")
    group.add_argument("--trust-remote-code", action="store_true", help="molmo: allow the model's own code")
    group.add_argument("--allow-download", action="store_true", help="molmo: allow fetching the weights")
    group.add_argument("--device", default="cuda")
    group.add_argument("--base-url", default=None, help="openai: endpoint base URL (http(s)://host:port)")
    group.add_argument("--model", default=None, help="openai: model name")
    group.add_argument("--api-key-env", default=None, help="openai: environment variable holding the key")
    group.add_argument("--timeout-s", type=float, default=60.0)


def reader_options(args: argparse.Namespace) -> ReaderOptions:
    return ReaderOptions(
        molmo_model_id=args.model_id,
        molmo_revision=args.revision,
        trust_remote_code=args.trust_remote_code,
        allow_download=args.allow_download,
        device=args.device,
        openai_base_url=args.base_url,
        openai_model=args.model,
        openai_api_key_env=args.api_key_env,
        timeout_s=args.timeout_s,
    )


def make_retriever(args: argparse.Namespace):
    from impedance_diffusion.retrieval.database import load_database
    from impedance_diffusion.retrieval.retriever import Retriever

    return Retriever(load_database(args.database), index_dir=args.index_dir)


def cmd_rag_build(args: argparse.Namespace) -> int:
    from impedance_diffusion.retrieval.database import load_database
    from impedance_diffusion.retrieval.embedder import SentenceEmbedder
    from impedance_diffusion.retrieval.index import default_cache_dir, load_or_build_index

    database = load_database(args.database)
    index = load_or_build_index(database, SentenceEmbedder(), args.index_dir, rebuild=True)
    folder = args.index_dir or default_cache_dir()
    print(f"built {len(index)} entries (database version {database.version}) in {folder}")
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
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for item in results:
            print(item["query"])
            for hit in item["results"]:
                print(f"  {hit['score']:.3f}  {hit['class']:<10} {hit['text']}")
    return 0


def cmd_perceive(args: argparse.Namespace) -> int:
    from impedance_diffusion.cli.plan import _camera_from_arg, read_image
    from impedance_diffusion.semantics.perceive import perceive

    reader = make_reader(args.reader, reader_options(args))
    obstacles = ()
    if args.scenario:
        from impedance_diffusion.world.camera import OrthoTopCamera
        from impedance_diffusion.world.render import render_topview
        from impedance_diffusion.world.scenario_io import load_scenario

        scenario = load_scenario(args.scenario)
        camera = OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, 128, 128)
        image = render_topview(scenario, camera)
        obstacles = scenario.obstacles
        to_metres = camera.pixels_to_metres
    else:
        image = read_image(args.image)
        camera = _camera_from_arg(args.camera, image)
        to_metres = camera.pixels_to_metres if camera else None
    result = perceive(image, reader, make_retriever(args), to_metres, obstacles).to_dict()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for obj in result["objects"]:
            where = (
                f"({obj['x_m']:.2f}, {obj['y_m']:.2f}) m"
                if obj["x_m"] is not None
                else f"({obj['u_px']:.1f}, {obj['v_px']:.1f}) px"
            )
            print(f"{obj['class']:<10} {where}  confidence {obj['confidence']:.2f}")
    return 0


def register_eval(verbs: argparse._SubParsersAction) -> None:
    rag = verbs.add_parser("rag", help="VLM-RAG accuracy: paper configurations, query set, detector")
    rag.add_argument("--json", required=True, help="output JSON")
    rag.add_argument(
        "--scenarios", default=None, help="scenario folder (default: the paper's, shipped with the package)"
    )
    rag.add_argument("--reader", choices=READER_NAMES, default="default")
    rag.add_argument("--detector-scenes", type=int, default=300, help="held-out renders for detector F1")
    add_reader_arguments(rag)
    _add_database_arguments(rag)
    rag.set_defaults(handler=cmd_eval_rag)


def cmd_eval_rag(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.rag_eval import evaluate_rag

    reader = make_reader(args.reader, reader_options(args))
    result = evaluate_rag(
        reader, make_retriever(args), args.scenarios, args.detector_scenes, detector=args.reader == "default"
    )
    write_json_atomic(Path(args.json), result)
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, list | dict)}, indent=2))
    return 0
