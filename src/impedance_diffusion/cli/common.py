"""What every `impdiff` verb shares: the parser class, the global options, result printing, common option groups.

A verb module exposes ``register(subparsers)`` and builds its parsers with the helpers here, so every verb has
the same ``-v``/``-q``, the same ``--json`` contract (the result as JSON on stdout and nothing else there), the
same ``--planner`` default and help text that shows each option's default.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from typing import Any

import numpy as np

from impedance_diffusion.errors import ConfigError, InputError, short_repr

PLANNERS = ("diffusion", "astar")
#: The verbs that plan on scenarios without flying (``plan``, ``eval planner``) also offer the FPV planner.
PLANNERS_WITH_FPV = (*PLANNERS, "fpv")
DEFAULT_PLANNER = "diffusion"
RESULT_STREAM = "result_stream"  # namespace attribute: where a verb's result goes (the real stdout)
SHOWN_PATHS = "shown_paths"  # namespace attribute: (staged folder, --out as given), see shown()


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to an option's help unless it says its default (as it must for ``None``)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "(default:" in text
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


class CliParser(argparse.ArgumentParser):
    """The parser class of `impdiff` and of all its verbs: help shows defaults; ``-v``/``-q`` on every level.

    The root parser gives ``-v``/``-q`` their defaults; each verb repeats them with a suppressed default, so they
    are accepted before or after the verb and a value given before the verb is not reset by the verb's parser.
    """

    def __init__(self, *args: Any, root: bool = False, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)
        default: Any = False if root else argparse.SUPPRESS
        group = self.add_argument_group("logging").add_mutually_exclusive_group()
        group.add_argument(
            "-v",
            "--verbose",
            action="store_true",
            default=default,
            help="debug logging from impedance_diffusion, and third-party libraries' warnings (hidden otherwise)",
        )
        group.add_argument(
            "-q", "--quiet", action="store_true", default=default, help="only warnings and errors on stderr"
        )


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """``--json``: the verb's result as JSON on stdout, nothing else on stdout (logs and progress on stderr)."""
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the result as JSON on stdout and nothing else there (logs and progress go to stderr)",
    )


def to_json(obj: Any) -> str:
    """``obj`` as indented, key-sorted JSON text."""
    return json.dumps(obj, indent=2, sort_keys=True)


def shown(args: argparse.Namespace, obj: Any) -> Any:
    """``obj`` (text, or JSON-like data) with the staged output folder's path replaced by ``--out`` as given.

    A verb that writes a folder works in a fresh folder beside ``--out`` (``args.out`` is that folder while
    it runs); what it reports names the paths its files have once that folder replaces ``--out``.
    """
    paths = getattr(args, SHOWN_PATHS, None)
    if paths is None:
        return obj
    stage, final = paths
    if isinstance(obj, str):
        return obj.replace(stage, final)
    if isinstance(obj, dict):
        return {key: shown(args, value) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return [shown(args, value) for value in obj]
    return obj


def emit_result(args: argparse.Namespace, result: Any, text: str | None = None) -> None:
    """Report a verb's result: as JSON with ``--json``, otherwise ``text`` (or the JSON when ``text`` is None).

    Args:
        args: the parsed arguments; ``args.json`` selects JSON, ``args.result_stream`` (set by ``main``) is
            the real stdout while the verb's other output is diverted to stderr.
        result: a JSON-serialisable result.
        text: the human-readable report (nothing is printed when it is empty).
    """
    stream = getattr(args, RESULT_STREAM, None) or sys.stdout
    result, text = shown(args, result), shown(args, text)
    if getattr(args, "json", False) or text is None:
        print(to_json(result), file=stream)
    elif text:
        print(text, file=stream)


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """``--max-time-s``, ``--no-animation``, ``--shape-setpoints`` and ``--plan-among-people``, read back by
    :func:`flight_config`."""
    parser.add_argument("--max-time-s", type=float, default=60.0, help="flight time limit in seconds")
    parser.add_argument("--no-animation", action="store_true", help="skip flight.gif")
    add_shaping_argument(parser)
    add_people_plan_argument(parser)


def add_people_plan_argument(parser: argparse.ArgumentParser) -> None:
    """``--plan-among-people`` / ``--no-plan-among-people`` (read back by :func:`with_flight_options`)."""
    parser.add_argument(
        "--plan-among-people",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="fly the leader on a space-time plan among the people while nobody walks at 1.2 m/s or faster "
        "(PeopleConfig.space_time, on by default; --no-plan-among-people: its TTC repulsion and gap "
        "acceptance instead; docs/benchmarks.md)",
    )


def with_flight_options(args: argparse.Namespace, flight):
    """``flight`` with ``--shape-setpoints`` (:func:`shapes_setpoints`) and ``--[no-]plan-among-people``
    applied."""
    if shapes_setpoints(args):
        flight = flight.with_shaped_setpoints()
    plan = getattr(args, "plan_among_people", None)
    if plan is not None:
        flight = flight.with_people_plan(plan)
    return flight


#: Backends whose drones are shaped unless ``--no-shape-setpoints``: a real Crazyflie (or its dry run) and
#: crazyflow's simulated one fly every setpoint they are sent.
SHAPED_BACKENDS = ("crazyflie", "crazyflow")


def add_shaping_argument(parser: argparse.ArgumentParser) -> None:
    """``--shape-setpoints`` / ``--no-shape-setpoints`` (read back by :func:`shapes_setpoints`)."""
    parser.add_argument(
        "--shape-setpoints",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="limit every drone's setpoint steps to what it can fly (speed and acceleration; docs/hardware.md); "
        f"default: on with --backend {' or '.join(SHAPED_BACKENDS)}, off in the embedded simulator",
    )


def shapes_setpoints(args: argparse.Namespace) -> bool:
    """Whether ``--shape-setpoints`` is on: as given, else on for the backends of :data:`SHAPED_BACKENDS`."""
    given = getattr(args, "shape_setpoints", None)
    if given is not None:
        return bool(given)
    return getattr(args, "backend", "sim") in SHAPED_BACKENDS


def flight_config(args: argparse.Namespace):
    """The :class:`~impedance_diffusion.flight.loop.FlightConfig` of :func:`add_flight_arguments`' options."""
    from impedance_diffusion.flight.loop import FlightConfig

    flight = FlightConfig(max_time_s=args.max_time_s, write_animation=not args.no_animation)
    return with_flight_options(args, flight)


def add_planner_argument(parser: argparse.ArgumentParser, choices: tuple[str, ...] = PLANNERS) -> None:
    """``--planner``: the same choices and default on every verb (A* is the baseline you ask for)."""
    parser.add_argument(
        "--planner",
        choices=choices,
        default=DEFAULT_PLANNER,
        help="global planner: the diffusion planner, or the A* baseline"
        + (" (fpv: the two-stage FPV diffusion planner, needs --checkpoint)" if "fpv" in choices else ""),
    )


def add_fpv_arguments(parser: argparse.ArgumentParser) -> None:
    """``--cross-modal`` and ``--via`` of ``--planner fpv`` (the paper's top-view deployment of the FPV model)."""
    group = parser.add_argument_group("fpv planner")
    group.add_argument(
        "--cross-modal",
        action="store_true",
        help="the FPV checkpoint on the top-view image through --via (out of its training distribution)",
    )
    group.add_argument("--via", help="with --cross-modal: midpoint pixel u,v of the planned top view")


def add_diffusion_arguments(parser: argparse.ArgumentParser, *, seed_option: str = "--seed") -> None:
    """The diffusion planner's checkpoint and sampler overrides (read by :func:`diffusion_sampler`).

    Also ``--fallback astar`` (read by :func:`diffusion_validity`) and, on the verbs that fly (those with
    ``seed_option="--sampler-seed"``), ``--allow-invalid``.

    Args:
        parser: the verb's parser.
        seed_option: the sampler-seed option; ``--sampler-seed`` on verbs whose ``--seed`` seeds the flight.
    """
    group = parser.add_argument_group("diffusion planner")
    group.add_argument(
        "--checkpoint",
        default=None,
        help="checkpoint folder; its config.json declares its kind, which must be the planner's "
        "(default: the shipped top-view checkpoint; with --planner fpv, the shipped FPV one)",
    )
    group.add_argument(
        "--scheduler",
        choices=("ddim", "dpm_solver", "ddpm"),
        default=None,
        help="denoising scheduler (default: the checkpoint's)",
    )
    group.add_argument(
        "--steps",
        type=int,
        default=None,
        help="denoising steps of every round (default: the checkpoint's, which may take more for the "
        "retries; ddpm: 100)",
    )
    group.add_argument(
        "--candidates",
        type=int,
        default=None,
        help="candidates sampled per query (default: the checkpoint's)",
    )
    group.add_argument(
        seed_option,
        dest="sampler_seed",
        type=int,
        default=None,
        help="sampler seed (default: the checkpoint's)",
    )
    group.add_argument(
        "--fallback",
        choices=("astar",),
        default=None,
        help="when no candidate is valid, A* on the occupancy estimate (labelled planner astar, fallback astar)",
    )
    if seed_option == "--sampler-seed":  # the verbs that fly
        group.add_argument(
            "--allow-invalid",
            action="store_true",
            help="fly a plan the planner marked invalid (valid: false)",
        )


def diffusion_sampler(args: argparse.Namespace, checkpoint=None):
    """The sampler settings: the checkpoint's (``--checkpoint`` unless given) defaults with the overrides.

    Raises:
        CheckpointError: a missing or unreadable checkpoint.
        ConfigError: invalid overrides.
    """
    from dataclasses import replace

    from impedance_diffusion.planning.diffusion.model import sampler_defaults

    sampler = sampler_defaults(topview_checkpoint(args) if checkpoint is None else checkpoint)
    overrides: dict[str, Any] = {}
    if args.sampler_seed is not None:
        overrides["seed"] = args.sampler_seed
    if args.scheduler is not None:  # the checkpoint's step counts are its scheduler's
        overrides["scheduler"] = args.scheduler
        overrides["retry_num_steps"] = None
        if args.scheduler == "ddpm" and args.steps is None:
            overrides["num_steps"] = 100
    if args.steps is not None:  # every round, the retries included
        overrides["num_steps"] = args.steps
        overrides["retry_num_steps"] = None
    if args.candidates is not None:
        overrides["num_candidates"] = args.candidates
    try:
        return replace(sampler, **overrides)
    except TypeError as exc:
        raise ConfigError(f"sampler settings: {exc}") from None


def diffusion_validity(args: argparse.Namespace):
    """The diffusion planner's validity settings: defaults with ``--fallback`` (None when not given)."""
    from impedance_diffusion.planning.validity import ValidityConfig

    fallback = getattr(args, "fallback", None)
    return None if fallback is None else ValidityConfig(fallback=fallback)


def mission_validity_options(args: argparse.Namespace) -> dict[str, Any]:
    """``MissionConfig`` keyword arguments of ``--fallback`` and ``--allow-invalid``."""
    return {
        "validity": diffusion_validity(args),
        "allow_invalid": bool(getattr(args, "allow_invalid", False)),
    }


def _with_validity(planner, args: argparse.Namespace):
    """``planner`` with ``--fallback`` applied when it is a planner that judges validity."""
    validity = diffusion_validity(args)
    if validity is not None and hasattr(planner, "validity"):
        planner.validity = validity
    return planner


def diffusion_settings(args: argparse.Namespace):
    """``(checkpoint folder, sampler settings)`` for ``--planner diffusion``, ``(None, None)`` otherwise."""
    if args.planner == "fpv":
        from impedance_diffusion.planning.fpv import fpv_leg_sampler

        folder = fpv_checkpoint(args)
        steps_given = args.steps is not None or args.scheduler is not None
        given = {"steps_given": steps_given, "candidates_given": args.candidates is not None}
        sampler = fpv_leg_sampler(diffusion_sampler(args, folder), **given)
        return folder, sampler
    if args.planner != "diffusion":
        refuse_diffusion_options(args)
        return None, None
    return topview_checkpoint(args), diffusion_sampler(args)


def topview_checkpoint(args: argparse.Namespace):
    """The checkpoint folder of ``--planner diffusion``: ``--checkpoint``, else the shipped top-view one."""
    from pathlib import Path

    from impedance_diffusion.assets import TOPVIEW_CHECKPOINT

    return TOPVIEW_CHECKPOINT if args.checkpoint is None else Path(args.checkpoint)


#: The diffusion planner's options (``argparse`` dest -> option) that no other planner reads.
_DIFFUSION_ONLY_OPTIONS = {
    "scheduler": "--scheduler",
    "steps": "--steps",
    "candidates": "--candidates",
    "sampler_seed": "--seed/--sampler-seed",
    "fallback": "--fallback",
    "plan_on": "--plan-on",
}


def refuse_diffusion_options(args: argparse.Namespace) -> None:
    """Refuse a diffusion-planner option given with ``--planner astar`` (it would be ignored).

    Raises:
        ConfigError: one line naming the option and the planner.
    """
    from impedance_diffusion.assets import TOPVIEW_CHECKPOINT

    given = [option for dest, option in _DIFFUSION_ONLY_OPTIONS.items() if getattr(args, dest, None) is not None]
    if getattr(args, "checkpoint", None) not in (None, str(TOPVIEW_CHECKPOINT)):
        given.insert(0, "--checkpoint")
    if given:
        raise ConfigError(
            f"{', '.join(given)}: option(s) of the diffusion planner, unused by --planner {args.planner}"
        )


def fpv_checkpoint(args: argparse.Namespace):
    """The FPV checkpoint folder of ``--planner fpv``: ``--checkpoint`` (whatever it names), else the shipped
    FPV one; its kind is checked when it is loaded.

    Raises:
        CheckpointError: (one line) no FPV checkpoint shipped and none given, or not a checkpoint folder.
    """
    from impedance_diffusion.planning.fpv import require_fpv_checkpoint

    return require_fpv_checkpoint(args.checkpoint)


def make_cli_planner(args: argparse.Namespace):
    """The :class:`~impedance_diffusion.planning.base.Planner` that ``--planner`` and the diffusion options name."""
    from impedance_diffusion.planning.scenario_planning import make_planner

    checkpoint, sampler = diffusion_settings(args)
    if args.planner == "fpv" and getattr(args, "cross_modal", False):
        from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
        from impedance_diffusion.planning.fpv import CrossModalFPVPlanner

        if getattr(args, "via", None) is None:
            raise ConfigError("--cross-modal needs --via U,V (the midpoint pixel of the top view)")
        leg = DiffusionPlanner.from_pretrained(checkpoint, sampler=sampler, kind="fpv")
        return _with_validity(CrossModalFPVPlanner(leg, parse_pixel(args.via, "via")), args)
    if getattr(args, "via", None) is not None and not getattr(args, "cross_modal", False):
        raise ConfigError("--via is only for --planner fpv --cross-modal (the FPV planner picks its own)")
    return _with_validity(make_planner(args.planner, checkpoint, sampler), args)


def load_diffusion_planner(args: argparse.Namespace, pixels_to_metres=None):
    """The diffusion planner from ``--checkpoint`` with the sampler overrides given on the command line."""
    from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner

    planner = DiffusionPlanner.from_pretrained(
        topview_checkpoint(args), sampler=diffusion_sampler(args), pixels_to_metres=pixels_to_metres
    )
    return _with_validity(planner, args)


def seeded_rng(seed: int, option: str = "--seed") -> np.random.Generator:
    """``numpy.random.default_rng(seed)`` for a seed given on the command line (must be in [0, 2**63 - 1])."""
    from impedance_diffusion.validation import check_int

    return np.random.default_rng(check_int("command line", option, seed, 0, error=InputError))


def parse_pixel(text: str | None, name: str) -> tuple[float, float]:
    """``'u,v'`` -> ``(u_px, v_px)``; ``name`` is the option, for the error message."""
    if text is None:
        raise InputError(f"--{name} u,v is required with --image")
    return parse_pair(text, f"--{name}", "'u,v' (pixels)")


def check_start_goal_px(start: tuple[float, float], goal: tuple[float, float], image: np.ndarray) -> None:
    """Refuse ``--start``/``--goal`` pixels outside ``image`` (H, W, 3) or at the same point (one line each)."""
    height_px, width_px = image.shape[:2]
    for name, (u, v) in (("start", start), ("goal", goal)):
        if not (-0.5 <= u <= width_px - 0.5 and -0.5 <= v <= height_px - 0.5):
            raise InputError(f"--{name} = {u:g},{v:g}: outside the {width_px} x {height_px} px image")
    if math.dist(start, goal) < 0.5:
        raise InputError(f"--goal = {goal[0]:g},{goal[1]:g}: start and goal are the same point")


def parse_pair(text: str | None, option: str, form: str = "'A,B'") -> tuple[float, float] | None:
    """``'A,B'`` -> two finite floats (None stays None); a one-line :class:`InputError` naming ``option`` and
    the expected ``form`` otherwise."""
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{option} = {short_repr(text)}: expected two numbers {form}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputError(f"{option} = {short_repr(text)}: expected finite numbers")
    return a, b


def image_camera_and_arena(
    camera_spec: str,
    image: np.ndarray,
    arena_text: str | None = None,
    ground_truth: Any = None,
    altitude_m: float = 1.0,
):
    """``--camera SPEC`` and ``--arena W,H`` -> ``(camera, Arena)``: the one reading `run`, `perceive` and
    `plan --image` share, so that the same flags place the same arena under the same camera.

    The arena is ``--arena`` when given, else the ``ground_truth`` scenario's, else what the spec names (an
    ortho view's coverage, a pinhole's or fisheye's floor footprint, a file's ``arena_m``); a ceiling camera
    is centred over that arena (:func:`impedance_diffusion.world.cameras.parse_camera_spec`).

    Args:
        camera_spec: the ``--camera`` text.
        image: (H, W, 3) the image the camera took (its size is the camera's).
        arena_text: the ``--arena`` text or None.
        ground_truth: a :class:`~impedance_diffusion.world.scenario.Scenario` whose arena is the default, or None.
        altitude_m: the flight altitude of the arena, metres.
    """
    from impedance_diffusion.world.cameras import parse_camera_spec
    from impedance_diffusion.world.scenario import Arena

    arena_m = parse_pair(arena_text, "--arena")
    if arena_m is None and ground_truth is not None:
        arena_m = (ground_truth.arena.width_m, ground_truth.arena.height_m)
    camera, (width_m, height_m) = parse_camera_spec(
        camera_spec, int(image.shape[1]), int(image.shape[0]), arena_m
    )
    return camera, Arena(width_m, height_m, altitude_m)


def read_image(path: str) -> np.ndarray:
    """Read an image file as RGB uint8 (H, W, 3): :func:`impedance_diffusion.image_io.read_image` (pixel cap)."""
    from impedance_diffusion.image_io import read_image as read_image_file

    return read_image_file(path)


def add_background_argument(parser: argparse.ArgumentParser) -> None:
    """``--background EMPTY.png``: the same camera's view of the empty arena (read by :func:`read_background`)."""
    parser.add_argument(
        "--background",
        default=None,
        help="with --image and --camera: the same camera's view of the empty arena (same size as --image); "
        "what differs from it is an obstacle, floor texture the same in both is not (docs/cameras.md)",
    )


def read_background(path: str | None, image: np.ndarray, image_path: str) -> np.ndarray | None:
    """The ``--background`` image (None when not given), read as ``--image`` is and of its size.

    Raises:
        InputError: an unreadable file, or one line naming both files and sizes when they differ.
    """
    if path is None:
        return None
    background = read_image(path)
    if background.shape[:2] != image.shape[:2]:
        raise InputError(
            f"--background {path}: {background.shape[1]} x {background.shape[0]} px, but --image {image_path} "
            f"is {image.shape[1]} x {image.shape[0]} px (the same camera's view of the empty arena)"
        )
    return background


def save_png(path: str, image: np.ndarray) -> None:
    """Write an RGB uint8 image (H, W, 3) as PNG atomically."""
    from PIL import Image

    from impedance_diffusion.atomic_io import write_bytes_atomic

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    write_bytes_atomic(path, buffer.getvalue())


def add_database_arguments(parser: argparse.ArgumentParser) -> None:
    """The impedance database and its index cache (read by :func:`make_retriever`)."""
    parser.add_argument(
        "--database", default=None, help="impedance database YAML (extends the shipped one; default: shipped)"
    )
    parser.add_argument(
        "--index-dir", default=None, help="index cache folder (default: $IMPDIFF_CACHE_DIR/rag)"
    )


def make_retriever(args: argparse.Namespace):
    """The retriever over ``--database`` with its index cached in ``--index-dir``."""
    from impedance_diffusion.retrieval.database import load_database
    from impedance_diffusion.retrieval.retriever import Retriever

    return Retriever(load_database(args.database), index_dir=args.index_dir)


def add_reader_arguments(parser: argparse.ArgumentParser) -> None:
    """``--reader`` and the VLM readers' options (read by :func:`reader_options`)."""
    from impedance_diffusion.perception.readers import READER_NAMES

    parser.add_argument(
        "--reader",
        choices=READER_NAMES,
        default="default",
        help="scene reader (default: the embedded detector)",
    )
    parser.add_argument(
        "--footprints",
        choices=("learned", "floor-colour"),  # semantics.footprints.FOOTPRINT_SOURCES (the CLI stays light)
        default="learned",
        help="where obstacle footprints come from without --background: 'learned' (default: the footprint "
        "segmenter on the arena's top view) or 'floor-colour' (a floor colour model fitted to the image)",
    )
    group = parser.add_argument_group("VLM readers (molmo, openai)")
    group.add_argument("--model-id", default=None, help="molmo: model id or local folder")
    group.add_argument("--revision", default=None, help="molmo: pinned 40-hex commit of the remote code")
    group.add_argument("--trust-remote-code", action="store_true", help="molmo: allow the model's own code")
    group.add_argument("--allow-download", action="store_true", help="molmo: allow fetching the weights")
    group.add_argument("--device", default=None, help="molmo: torch device (default: cuda)")
    group.add_argument("--base-url", default=None, help="openai: endpoint base URL (http(s)://host:port)")
    group.add_argument("--model", default=None, help="openai: model name")
    group.add_argument("--api-key-env", default=None, help="openai: environment variable holding the key")
    group.add_argument(
        "--timeout-s", type=float, default=None, help="openai: request timeout in seconds (default: 60.0)"
    )


def make_scene_reader(args: argparse.Namespace):
    """The scene reader named by ``--reader`` with the VLM options from the command line."""
    from impedance_diffusion.perception.readers import ReaderOptions, make_reader

    _refuse_other_readers_options(args)
    defaults = ReaderOptions()
    options = ReaderOptions(
        molmo_model_id=args.model_id,
        molmo_revision=args.revision,
        trust_remote_code=args.trust_remote_code,
        allow_download=args.allow_download,
        device=defaults.device if args.device is None else args.device,
        openai_base_url=args.base_url,
        openai_model=args.model,
        openai_api_key_env=args.api_key_env,
        timeout_s=defaults.timeout_s if args.timeout_s is None else args.timeout_s,
    )
    return make_reader(args.reader, options)


#: Each VLM reader's options (``argparse`` dest -> option); no other reader reads them.
_READER_OPTIONS = {
    "molmo": {
        "model_id": "--model-id",
        "revision": "--revision",
        "trust_remote_code": "--trust-remote-code",
        "allow_download": "--allow-download",
        "device": "--device",
    },
    "openai": {
        "base_url": "--base-url",
        "model": "--model",
        "api_key_env": "--api-key-env",
        "timeout_s": "--timeout-s",
    },
}


def _refuse_other_readers_options(args: argparse.Namespace) -> None:
    """Refuse a reader option given with a reader that does not read it (it would be ignored)."""
    for reader, options in _READER_OPTIONS.items():
        if reader == args.reader:
            continue
        given = [option for dest, option in options.items() if getattr(args, dest, None) not in (None, False)]
        if given:
            raise ConfigError(f"{', '.join(given)}: option(s) of --reader {reader}, unused by --reader {args.reader}")
