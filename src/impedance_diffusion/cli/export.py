"""`impdiff export`: a planned path as a timed CSV or as Crazyflie polynomial pieces, for other flight stacks."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_file, write_text_atomic
from impedance_diffusion.cli.common import add_json_flag, emit_result, parse_pair
from impedance_diffusion.errors import InputError
from impedance_diffusion.flight.export import (
    CRAZYFLIE_MAX_PIECES,
    EXPORT_FORMATS,
    YAW_MODES,
    ExportConfig,
    fit_within_accel,
    max_fit_error_m,
    parse_path_csv,
    peak_acceleration_m_s2,
    poly_csv,
    sample_times_s,
    timed_csv,
    timed_path,
)

logger = logging.getLogger(__name__)
DEFAULT_OUT = {"timed-csv": "path_timed.csv", "crazyflie-poly": "path_poly.csv"}


def register(sub: argparse._SubParsersAction) -> None:
    """Register `export`."""
    defaults = ExportConfig()
    export = sub.add_parser(
        "export", help="export a planned path as a timed CSV or as Crazyflie polynomial pieces"
    )
    export.add_argument(
        "path", help="path.csv of `impdiff plan` (or its plan.json, or the folder: its path.csv is read)"
    )
    export.add_argument(
        "--format",
        choices=EXPORT_FORMATS,
        default="timed-csv",
        help="timed-csv: t_s,x_m,y_m,z_m,yaw_rad rows; crazyflie-poly: 7th-order pieces for upload_trajectory",
    )
    export.add_argument(
        "--out", help="output CSV (default: path_timed.csv or path_poly.csv next to the input)"
    )
    export.add_argument(
        "--cruise-speed-m-s", type=float, default=defaults.cruise_speed_m_s, help="cruise speed (m/s)"
    )
    export.add_argument(
        "--max-accel-m-s2",
        type=float,
        default=defaults.max_accel_m_s2,
        help="acceleration limit of the timed path and of every polynomial piece (m/s^2)",
    )
    frame = export.add_mutually_exclusive_group()
    frame.add_argument(
        "--swarm",
        help="swarm file: write the world frame its `frame` defines (the drones' estimator frame), "
        "not the arena frame",
    )
    frame.add_argument(
        "--origin",
        metavar="X,Y",
        help="write a world frame whose origin is the arena point X,Y (m), axes as the arena's "
        "(e.g. 1.75,1.75: the centre of a 3.5 m arena)",
    )
    export.add_argument(
        "--corner-radius-m", type=float, default=defaults.corner_radius_m, help="corner rounding (m)"
    )
    export.add_argument("--yaw", choices=YAW_MODES, default=defaults.yaw, help="yaw along the path, or fixed")
    export.add_argument("--yaw-rad", type=float, default=defaults.fixed_yaw_rad, help="yaw of --yaw fixed")
    export.add_argument(
        "--sample-period-s", type=float, default=defaults.sample_period_s, help="timed-csv row spacing (s)"
    )
    export.add_argument(
        "--piece-duration-s",
        type=float,
        default=defaults.piece_duration_s,
        help="longest polynomial piece (s)",
    )
    export.add_argument(
        "--altitude-m", type=float, default=1.0, help="altitude of a path.csv without a z_m column"
    )
    add_json_flag(export)
    export.set_defaults(handler=cmd_export)


def input_csv(path: str) -> Path:
    """The path.csv named by ``path``: the file itself, the path.csv beside a plan.json, or in a folder."""
    given = Path(path)
    if given.is_dir():
        return given / "path.csv"
    if given.suffix.lower() == ".json":
        return given.with_name("path.csv")
    return given


def read_text(path: Path) -> str:
    """The file's text (a regular file, at most 16 MiB, UTF-8 with or without a byte-order mark).

    Raises:
        InputError: one line: missing, a directory, FIFO or device, too large, unreadable or not UTF-8.
    """
    from impedance_diffusion.input_files import read_text_file

    return read_text_file(path, "path CSV")


def parse_origin(text: str) -> tuple[float, float]:
    """``'X,Y'`` -> the arena point ``(x_m, y_m)`` that is the world's origin; one-line error otherwise."""
    return parse_pair(text, "--origin", "'X,Y' (metres)")


def world_frame(args: argparse.Namespace):
    """The arena -> world transform of ``--swarm`` or ``--origin`` and its description; None: the arena frame."""
    from impedance_diffusion.backends.crazyflie.swarm_file import FrameTransform, load_swarm_file

    if args.swarm:
        return load_swarm_file(args.swarm).frame, f"world frame of {args.swarm}"
    if args.origin:
        x, y = parse_origin(args.origin)
        return FrameTransform(
            translation_m=(-x, -y, 0.0)
        ), f"world frame with its origin at arena ({x:g}, {y:g})"
    return None, "arena frame"


def cmd_export(args: argparse.Namespace) -> int:
    config = ExportConfig(
        cruise_speed_m_s=args.cruise_speed_m_s,
        max_accel_m_s2=args.max_accel_m_s2,
        corner_radius_m=args.corner_radius_m,
        yaw=args.yaw,
        fixed_yaw_rad=args.yaw_rad,
        sample_period_s=args.sample_period_s,
        piece_duration_s=args.piece_duration_s,
    )
    source = input_csv(args.path)
    out = Path(args.out) if args.out else source.parent / DEFAULT_OUT[args.format]
    if out.resolve() == source.resolve():
        raise InputError(f"{out}: the output would overwrite the input path")
    prepare_output_file(out, "export file")
    frame, frame_text = world_frame(args)
    path_m = parse_path_csv(read_text(source), str(source), args.altitude_m)
    if frame is not None:
        path_m = frame.to_world(path_m)
    if args.format == "timed-csv":
        timed = timed_path(path_m, config)
    else:
        timed, pieces = fit_within_accel(path_m, config)
    result: dict[str, object] = {
        "input": str(source),
        "out": str(out),
        "format": args.format,
        "frame": frame_text,
        "duration_s": round(timed.duration_s, 4),
        "length_m": round(timed.profile.length_m, 4),
    }
    if args.format == "timed-csv":
        write_text_atomic(out, timed_csv(timed, config.sample_period_s))
        result["num_rows"] = len(sample_times_s(timed.duration_s, config.sample_period_s))
        text = f"wrote {out} ({frame_text}): {result['num_rows']} rows over {timed.duration_s:.2f} s"
    else:
        write_text_atomic(out, poly_csv(pieces))
        error = max_fit_error_m(timed, pieces)
        result.update(
            num_pieces=pieces.num_pieces,
            max_fit_error_m=round(error, 6),
            peak_accel_m_s2=round(peak_acceleration_m_s2(pieces), 4),
        )
        if pieces.num_pieces > CRAZYFLIE_MAX_PIECES:
            logger.warning(
                "%d pieces: a Crazyflie's trajectory memory holds %d (raise --piece-duration-s or split the path)",
                pieces.num_pieces,
                CRAZYFLIE_MAX_PIECES,
            )
        text = (
            f"wrote {out} ({frame_text}): {pieces.num_pieces} pieces over {timed.duration_s:.2f} s "
            f"(max {error * 1000:.1f} mm from the timed path)"
        )
    emit_result(args, result, text)
    return 0
