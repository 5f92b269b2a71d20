"""Hostile inputs, second pass: flying blind, special files, sizes before allocation, promised inputs.

The same contract as :mod:`tests.adversarial.test_inputs` (exit code 2, one short line naming the input, no
traceback, under 5 s) for these classes:

- a camera that sees the arena under the ground-resolution floor (a 179 degree lens, a tiny image, a
  kilometre-wide ortho view, a homography or calibration of the same kind) on ``perceive``, ``plan --image``
  and ``run`` with every backend;
- a FIFO, a device or a socket given as any input file (image, camera files, scenario, swarm file, path CSV,
  database, index, checkpoint config, MovingAI map): refused, never blocking (an alarm fails the test instead
  of hanging it);
- sizes bounded before allocation (arena sides, obstacle count, map sizes, image file size);
- an input the command line accepts but would not use (``--video-fps`` without ``--video``).

It also checks what must pass: a CSV or scenario with a UTF-8 byte-order mark, and an EXIF-rotated image read
upright by every verb.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from impedance_diffusion.assets import TOPVIEW_CHECKPOINT, data_file, paper_scenarios_dir
from impedance_diffusion.cli.main import main
from impedance_diffusion.world.scenario import MAX_ARENA_SIDE_M
from impedance_diffusion.world.scenario_fields import MAX_OBSTACLES
from tests.adversarial.test_inputs import MAX_SECONDS, MAX_STDERR_CHARS, SCENARIO, _write

E1 = str(paper_scenarios_dir() / "e1_a.yaml")
SWARM = str(data_file("swarm_example.yaml"))
ALARM_S = 20  # a read that blocks fails the test after this long instead of hanging the suite


def _image(tmp: Path, side_px: int = 64, name: str = "top.png", size: tuple[int, int] | None = None) -> str:
    width, height = size or (side_px, side_px)
    path = tmp / name
    Image.fromarray(np.full((height, width, 3), 255, np.uint8)).save(path)
    return str(path)


def _fifo(tmp: Path, name: str) -> str:
    path = tmp / name
    os.mkfifo(path)
    return str(path)


def _socket(tmp: Path, name: str) -> str:
    path = tmp / name
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    _SOCKETS.append(server)
    return str(path)


_SOCKETS: list[socket.socket] = []


def _run(tmp: Path, *extra: str, image: str | None = None, camera: str = "ortho:3.5,3.5") -> list[str]:
    return [
        "run",
        "--image",
        image or _image(tmp),
        "--camera",
        camera,
        "--start",
        "0.7,1.75",
        "--goal",
        "2.8,1.75",
        "--planner",
        "astar",
        "--no-animation",
        "--out",
        str(tmp / "out"),
        *extra,
    ]


def _plan(tmp: Path, camera: str, image: str | None = None) -> list[str]:
    image = image or _image(tmp)
    return [
        "plan",
        "--image",
        image,
        "--camera",
        camera,
        "--start",
        "5,5",
        "--goal",
        "50,50",
        "--out",
        str(tmp / "o"),
    ]


def _perceive(tmp: Path, camera: str, *extra: str, image: str | None = None) -> list[str]:
    return ["perceive", "--image", image or _image(tmp), "--camera", camera, *extra]


def _homography(tmp: Path, floor_side_m: float, name: str = "marks.yaml", extra: str = "") -> str:
    """Four marks mapping the corners of a 64 x 64 px image onto a ``floor_side_m`` square (+ ``extra``)."""
    return _write(tmp, name, _homography_text(floor_side_m) + extra)


def _calib(tmp: Path, focal_px: float, name: str = "calib.yaml") -> str:
    """A camera 4.4 m above the middle of a 3.5 m arena, looking down, with focal length ``focal_px``."""
    text = (
        f"fx: {focal_px}\nfy: {focal_px}\ncx: 31.5\ncy: 31.5\n"
        "pose: {position_m: [1.75, 1.75, 4.4], yaw_deg: 0.0}\narena_m: [3.5, 3.5]\n"
    )
    return _write(tmp, name, text)


def _scenario(tmp: Path, old: str, new: str, name: str = "bad.yaml") -> str:
    assert old in SCENARIO
    return _write(tmp, name, SCENARIO.replace(old, new, 1))


def _many_obstacles(tmp: Path, count: int) -> str:
    data = yaml.safe_load(SCENARIO)
    data["obstacles"] = [{"name": f"o{i}", "kind": "cylinder", "x_m": 1.0, "y_m": 3.0} for i in range(count)]
    return _write(tmp, "many.yaml", yaml.safe_dump(data, default_flow_style=None))


def _checkpoint_with_fifo_config(tmp: Path) -> str:
    folder = tmp / "ckpt"
    shutil.copytree(TOPVIEW_CHECKPOINT, folder)
    (folder / "config.json").unlink()
    os.mkfifo(folder / "config.json")
    return str(folder)


def _movingai(tmp: Path, map_text: str, scen_text: str | None = None) -> list[str]:
    folder = tmp / "bench" / "movingai" / "maps"
    folder.mkdir(parents=True)
    (folder / "m.map").write_text(map_text)
    if scen_text is not None:
        (folder / "m.map.scen").write_text(scen_text)
    return [
        "eval",
        "planner",
        "--movingai",
        str(tmp / "bench"),
        "--planner",
        "astar",
        "--out",
        str(tmp / "r.json"),
    ]


def _octile(side: int) -> str:
    return f"type octile\nheight {side}\nwidth {side}\nmap\n" + ("." * side + "\n") * side


Case = Callable[[Path], tuple[list[str], list[str]]]

CASES: dict[str, Case] = {
    # --- flying blind: the ground-resolution floor, every verb and backend --------------------------------
    "run-pinhole-179-deg-on-the-e6-image": lambda t: (
        _run(
            t,
            "--arena",
            "3.5,3.5",
            image=str(data_file("e6_ceiling_1920x1080.png")),
            camera="pinhole:4.4,179",
        ),
        ["pinhole:4.4,179", "px/m", "1920 x 1080", "minimum of 10 px/m"],
    ),
    "run-pinhole-179-deg-footprint-arena": lambda t: (
        _run(t, camera="pinhole:4.4,179"),
        ["pinhole:4.4,179", "px/m"],
    ),
    "run-one-pixel-image": lambda t: (_run(t, image=_image(t, 1)), ["top.png", "1 x 1 px"]),
    "run-eight-pixel-image": lambda t: (_run(t, image=_image(t, 8)), ["ortho:3.5,3.5", "2.29 px/m", "8 x 8"]),
    "run-ortho-1-cm-arena": lambda t: (
        _run(t, camera="ortho:0.01,0.01"),
        ["ortho:0.01,0.01", "arena", "0.5"],
    ),
    "run-ortho-1-cm-view-of-the-arena": lambda t: (
        _run(t, "--arena", "3.5,3.5", camera="ortho:0.01,0.01"),
        ["ortho:0.01,0.01", "sees no part"],
    ),
    "run-ortho-1e6-m": lambda t: (_run(t, camera="ortho:1e6,1e6"), ["ortho:1e6,1e6", "px/m"]),
    "run-arena-1e6-m": lambda t: (_run(t, "--arena", "1e6,1e6"), ["ortho:3.5,3.5", "sees no part", "1e+06"]),
    "run-arena-10-cm": lambda t: (_run(t, "--arena", "0.1,0.1", image=_image(t, 512)), ["--arena", "0.5"]),
    "run-crazyflie-dry-run-pinhole-179": lambda t: (
        _run(t, "--backend", "crazyflie", "--dry-run", "--swarm", SWARM, camera="pinhole:4.4,179"),
        ["pinhole:4.4,179", "px/m"],
    ),
    "run-crazyflow-pinhole-179": lambda t: (
        _run(t, "--backend", "crazyflow", "--ground-truth", E1, camera="pinhole:4.4,179"),
        ["pinhole:4.4,179", "px/m"],
    ),
    "run-sim-ground-truth-pinhole-179": lambda t: (
        _run(t, "--ground-truth", E1, camera="pinhole:4.4,179"),
        ["pinhole:4.4,179", "px/m"],
    ),
    "run-homography-of-a-kilometre": lambda t: (
        _run(t, "--arena", "3.5,3.5", camera=f"homography:{_homography(t, 1000.0)}"),
        ["marks.yaml", "px/m"],
    ),
    "run-calib-short-focal-length": lambda t: (
        _run(t, camera=f"calib:{_calib(t, 2.0)}"),
        ["calib.yaml", "px/m"],
    ),
    "perceive-pinhole-179": lambda t: (_perceive(t, "pinhole:4.4,179"), ["pinhole:4.4,179", "px/m"]),
    "perceive-one-pixel-image": lambda t: (_perceive(t, "ortho:3.5,3.5", image=_image(t, 1)), ["1 x 1 px"]),
    "perceive-ortho-1-cm": lambda t: (_perceive(t, "ortho:0.01,0.01"), ["ortho:0.01,0.01", "arena"]),
    "perceive-world-ortho-1e6": lambda t: (
        _perceive(t, "ortho:1e6,1e6", "--scenario-out", str(t / "w.yaml")),
        ["ortho:1e6,1e6", "px/m"],
    ),
    "perceive-world-arena-1e6": lambda t: (
        _perceive(t, "ortho:3.5,3.5", "--scenario-out", str(t / "w.yaml"), "--arena", "1e6,1e6"),
        ["sees no part", "1e+06"],
    ),
    "perceive-no-camera-one-pixel": lambda t: (["perceive", "--image", _image(t, 1)], ["1 x 1 px"]),
    "plan-image-pinhole-179": lambda t: (_plan(t, "pinhole:4.4,179"), ["pinhole:4.4,179", "px/m"]),
    "plan-image-ortho-1e6": lambda t: (_plan(t, "ortho:1e6,1e6"), ["ortho:1e6,1e6", "px/m"]),
    "plan-image-ortho-1-cm": lambda t: (_plan(t, "ortho:0.01,0.01"), ["ortho:0.01,0.01", "arena"]),
    "plan-image-one-pixel-no-camera": lambda t: (
        ["plan", "--image", _image(t, 1), "--start", "0,0", "--goal", "1,1", "--out", str(t / "o")],
        ["1 x 1 px"],
    ),
    "plan-image-calib-short-focal-length": lambda t: (
        _plan(t, f"calib:{_calib(t, 2.0)}"),
        ["calib.yaml", "px/m"],
    ),
    # --- special files: FIFOs, devices, sockets never block -----------------------------------------------
    "fifo-as-plan-image": lambda t: (
        ["plan", "--image", _fifo(t, "in.png"), "--start", "1,1", "--goal", "5,5", "--out", str(t / "o")],
        ["in.png", "FIFO"],
    ),
    "fifo-as-perceive-image": lambda t: (["perceive", "--image", _fifo(t, "in.png")], ["in.png", "FIFO"]),
    "fifo-as-run-image": lambda t: (_run(t, image=_fifo(t, "in.png")), ["in.png", "FIFO"]),
    "link-to-fifo-as-image": lambda t: (
        _run(t, image=str(_link(t, _fifo(t, "in.png"), "link.png"))),
        ["link.png", "FIFO"],
    ),
    "socket-as-image": lambda t: (_run(t, image=_socket(t, "s.png")), ["s.png", "socket"]),
    "dev-null-as-image": lambda t: (_run(t, image="/dev/null"), ["/dev/null", "device"]),
    "fifo-as-calib-file": lambda t: (_run(t, camera=f"calib:{_fifo(t, 'c.yaml')}"), ["c.yaml", "FIFO"]),
    "fifo-as-homography-file": lambda t: (
        _run(t, camera=f"homography:{_fifo(t, 'h.yaml')}"),
        ["h.yaml", "FIFO"],
    ),
    "fifo-as-scenario-validate": lambda t: (["scenario", "validate", _fifo(t, "s.yaml")], ["s.yaml", "FIFO"]),
    "fifo-as-fly-scenario": lambda t: (
        ["fly", _fifo(t, "s.yaml"), "--planner", "astar", "--out", str(t / "o")],
        ["s.yaml", "FIFO"],
    ),
    "fifo-as-plan-scenario": lambda t: (
        ["plan", "--scenario", _fifo(t, "s.yaml"), "--planner", "astar", "--out", str(t / "o")],
        ["s.yaml", "FIFO"],
    ),
    "fifo-as-ground-truth": lambda t: (_run(t, "--ground-truth", _fifo(t, "g.yaml")), ["g.yaml", "FIFO"]),
    "fifo-as-swarm-file": lambda t: (
        _run(t, "--backend", "crazyflie", "--dry-run", "--swarm", _fifo(t, "swarm.yaml")),
        ["swarm.yaml", "FIFO"],
    ),
    "fifo-as-path-csv": lambda t: (
        ["export", _fifo(t, "path.csv"), "--out", str(t / "x.csv")],
        ["path.csv", "FIFO"],
    ),
    "dev-zero-as-path-csv": lambda t: (
        ["export", "/dev/zero", "--out", str(t / "x.csv")],
        ["/dev/zero", "device"],
    ),
    "path-csv-over-16-mib": lambda t: (
        ["export", _write(t, "big.csv", "x_m,y_m\n" + "1.0,2.0\n" * (2_200_000)), "--out", str(t / "x.csv")],
        ["big.csv", "larger than"],
    ),
    "fifo-as-database": lambda t: (
        ["rag", "query", "a chair", "--database", _fifo(t, "db.yaml")],
        ["db.yaml", "FIFO"],
    ),
    "fifo-as-campaign-index": lambda t: (
        ["campaign", "--scenarios", _fifo(t, "index.yaml"), "--planner", "astar", "--out", str(t / "o")],
        ["index.yaml", "FIFO"],
    ),
    "fifo-as-checkpoint-config": lambda t: (
        [
            "plan",
            "--image",
            _image(t),
            "--start",
            "1,1",
            "--goal",
            "50,50",
            "--checkpoint",
            _checkpoint_with_fifo_config(t),
            "--out",
            str(t / "o"),
        ],
        ["config.json"],
    ),
    "fifo-as-movingai-map": lambda t: (_movingai_fifo(t), ["no MovingAI .map files"]),
    "socket-as-scenario": lambda t: (["scenario", "validate", _socket(t, "s.yaml")], ["s.yaml", "socket"]),
    "image-file-over-512-mib-sparse": lambda t: (
        _run(t, image=_sparse(t, "huge.png", 600 << 20)),
        ["huge.png", "bytes"],
    ),
    # --- sizes bounded before allocation -------------------------------------------------------------------
    "scenario-arena-1e6-m": lambda t: (
        ["scenario", "validate", _scenario(t, "width_m: 3.5", "width_m: 1000000.0")],
        ["bad.yaml", "arena.width_m", str(MAX_ARENA_SIDE_M)],
    ),
    "fly-scenario-arena-1e6-m": lambda t: (
        [
            "fly",
            _scenario(t, "height_m: 3.5", "height_m: 1.0e6"),
            "--planner",
            "astar",
            "--out",
            str(t / "o"),
        ],
        ["bad.yaml", "arena.height_m"],
    ),
    "fly-scenario-arena-1000-m": lambda t: (
        [
            "fly",
            _big_arena(t),
            "--planner",
            "astar",
            "--out",
            str(t / "o"),
        ],
        ["E1_A: ceiling camera", "1000 x 1000 m", "2048 x 2048", "px/m"],
    ),
    "scenario-too-many-obstacles": lambda t: (
        ["scenario", "validate", _many_obstacles(t, MAX_OBSTACLES + 1)],
        ["many.yaml", "obstacles", str(MAX_OBSTACLES)],
    ),
    "homography-arena-1e6": lambda t: (
        _run(t, camera=f"homography:{_homography(t, 3.5, 'h.yaml', 'arena_m: [1000000.0, 1000000.0]')}"),
        ["h.yaml", "sees no part", "1e+06"],
    ),
    "movingai-scen-row-out-of-the-map": lambda t: (
        _movingai(t, _octile(16), "version 1\n0\tm.map\t16\t16\t3\t3\t40\t40\t12.0\n"),
        ["m.map.scen", "line 2", "goal", "(40, 40)", "16 x 16"],
    ),
    "movingai-scen-negative-cell": lambda t: (
        _movingai(t, _octile(16), "version 1\n0\tm.map\t16\t16\t-1\t3\t4\t4\t12.0\n"),
        ["m.map.scen", "start", "(-1, 3)"],
    ),
    "movingai-scen-for-another-map-size": lambda t: (
        _movingai(t, _octile(16), "version 1\n0\tm.map\t64\t64\t3\t3\t40\t40\t52.0\n"),
        ["m.map.scen", "64 x 64", "16 x 16"],
    ),
    "movingai-map-header-1e9-cells": lambda t: (
        _movingai(t, "type octile\nheight 1000000000\nwidth 1000000000\nmap\n...\n"),
        ["m.map", "height", "8192"],
    ),
    # --- an accepted input that would be ignored -------------------------------------------------------------
    "run-video-fps-without-video": lambda t: (_run(t, "--video-fps", "10"), ["--video-fps", "--video"]),
    "plan-astar-steps": lambda t: (
        ["plan", "--scenario", E1, "--planner", "astar", "--steps", "5", "--out", str(t / "o")],
        ["--steps", "unused by --planner astar"],
    ),
    "plan-astar-checkpoint": lambda t: (
        ["plan", "--scenario", E1, "--planner", "astar", "--checkpoint", str(t), "--out", str(t / "o")],
        ["--checkpoint", "unused by --planner astar"],
    ),
    "plan-astar-seed": lambda t: (
        ["plan", "--scenario", E1, "--planner", "astar", "--seed", "3", "--out", str(t / "o")],
        ["--seed", "unused by --planner astar"],
    ),
    "fly-astar-fallback-astar": lambda t: (
        ["fly", E1, "--planner", "astar", "--fallback", "astar", "--out", str(t / "o")],
        ["--fallback", "unused by --planner astar"],
    ),
    "campaign-astar-sampler-seed": lambda t: (
        ["campaign", "--scenarios", E1, "--planner", "astar", "--sampler-seed", "3", "--out", str(t / "o")],
        ["--sampler-seed", "unused by --planner astar"],
    ),
    "eval-planner-astar-candidates": lambda t: (
        [
            "eval",
            "planner",
            "--scenarios",
            str(paper_scenarios_dir()),
            "--planner",
            "astar",
            "--candidates",
            "4",
        ],
        ["--candidates", "unused by --planner astar"],
    ),
    "run-astar-scheduler": lambda t: (
        _run(t, "--scheduler", "ddim"),
        ["--scheduler", "unused by --planner astar"],
    ),
    "perceive-default-reader-openai-options": lambda t: (
        ["perceive", "--image", _image(t), "--base-url", "http://127.0.0.1:9", "--model", "m"],
        ["--base-url, --model", "--reader openai", "unused by --reader default"],
    ),
    "perceive-openai-reader-molmo-options": lambda t: (
        [
            "perceive",
            "--image",
            _image(t),
            "--reader",
            "openai",
            "--base-url",
            "http://127.0.0.1:9",
            "--device",
            "cpu",
        ],
        ["--device", "--reader molmo", "unused by --reader openai"],
    ),
    "perceive-start-without-scenario-out": lambda t: (
        _perceive(t, "ortho:3.5,3.5", "--start", "1,1"),
        ["--start", "--scenario-out"],
    ),
    "perceive-scenario-with-camera": lambda t: (
        ["perceive", "--scenario", E1, "--camera", "ortho:3.5,3.5"],
        ["--camera", "with --image"],
    ),
    "perceive-arena-without-camera": lambda t: (
        ["perceive", "--image", _image(t), "--arena", "3,3"],
        ["--arena", "unused"],
    ),
    "plan-scenario-with-camera": lambda t: (
        ["plan", "--scenario", E1, "--planner", "astar", "--camera", "ortho:3.5,3.5", "--out", str(t / "o")],
        ["--camera", "with --image"],
    ),
    "plan-scenario-with-runtime-backend": lambda t: (
        ["plan", "--scenario", E1, "--backend", "torch", "--out", str(t / "o")],
        ["--backend torch", "with --image"],
    ),
    "plan-astar-threads": lambda t: (
        ["plan", "--scenario", E1, "--planner", "astar", "--threads", "1", "--out", str(t / "o")],
        ["--threads", "astar"],
    ),
    "render-pinhole-with-size": lambda t: (
        ["scenario", "render", E1, "--camera", "pinhole", "--size", "128", "--out", str(t / "r.png")],
        ["--size", "pinhole"],
    ),
    "fly-table-semantics-with-reader": lambda t: (
        ["fly", E1, "--planner", "astar", "--semantics", "table", "--reader", "molmo", "--out", str(t / "o")],
        ["--reader", "--semantics table"],
    ),
    "run-default-reader-timeout": lambda t: (_run(t, "--timeout-s", "5"), ["--timeout-s", "--reader openai"]),
}


def _big_arena(tmp: Path) -> str:
    text = SCENARIO.replace("width_m: 3.5", "width_m: 1000.0", 1).replace(
        "height_m: 3.5", "height_m: 1000.0", 1
    )
    return _write(tmp, "big.yaml", text)


def _homography_text(floor_side_m: float) -> str:
    s = floor_side_m
    pairs = [((0, 63), (0, 0)), ((63, 63), (s, 0)), ((63, 0), (s, s)), ((0, 0), (0, s))]
    return "pairs:\n" + "".join(
        f"  - {{pixel: [{u}, {v}], floor_m: [{x}, {y}]}}\n" for (u, v), (x, y) in pairs
    )


def _link(tmp: Path, target: str, name: str) -> Path:
    link = tmp / name
    link.symlink_to(target)
    return link


def _sparse(tmp: Path, name: str, size_bytes: int) -> str:
    path = tmp / name
    with path.open("wb") as handle:
        handle.write(Path(_image(tmp, 64, "small.png")).read_bytes())
        handle.truncate(size_bytes)  # a hole: no disk is used
    return str(path)


def _movingai_fifo(tmp: Path) -> list[str]:
    argv = _movingai(tmp, _octile(16))
    fifo = tmp / "bench" / "movingai" / "maps" / "m.map"
    fifo.unlink()
    os.mkfifo(fifo)
    return argv


def _alarm(signum, frame):  # noqa: ARG001 - the signal handler's signature
    raise TimeoutError(f"an input read blocked for {ALARM_S} s")


@pytest.fixture(autouse=True)
def _never_block():
    """Fail (not hang) a case whose input read blocks; close the sockets a case bound."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(ALARM_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        while _SOCKETS:
            _SOCKETS.pop().close()


@pytest.fixture(scope="module", autouse=True)
def _heavy_imports_done():
    """Import torch, diffusers and the verbs' modules once, so that the timing measures the input's cost."""
    import importlib

    for module in (
        "impedance_diffusion.planning.diffusion.planner",
        "impedance_diffusion.flight.loop",
        "impedance_diffusion.pipeline",
        "impedance_diffusion.evaluation.planner_cases",
    ):
        importlib.import_module(module)


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_input_is_one_short_line(name, tmp_path, capsys):
    argv, fragments = CASES[name](tmp_path)
    capsys.readouterr()
    t0 = time.process_time()  # this process's CPU time: refused before the work, however loaded the machine
    code = main(["-q", *argv])
    elapsed_s = time.process_time() - t0
    _, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, (code, err[:2000])
    assert len(lines) == 1, err[:2000]
    assert "Traceback" not in err
    assert lines[0].startswith("impdiff: error: "), lines[0]
    assert len(err) < MAX_STDERR_CHARS, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert elapsed_s < MAX_SECONDS, f"{name} took {elapsed_s:.1f} s of CPU"


def test_a_path_csv_with_a_byte_order_mark_is_exported(tmp_path, capsys):
    source = tmp_path / "path.csv"
    source.write_bytes("\ufeffx_m,y_m,z_m\n0.5,0.5,1.0\n2.0,1.5,1.0\n3.0,3.0,1.0\n".encode())
    assert main(["-q", "export", str(source), "--out", str(tmp_path / "timed.csv"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["length_m"] == pytest.approx(np.hypot(1.5, 1.0) + np.hypot(1.0, 1.5), abs=0.05)


def test_a_scenario_with_a_byte_order_mark_validates(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + SCENARIO.encode())
    assert main(["-q", "scenario", "validate", str(path)]) == 0


def test_a_sharp_enough_camera_still_runs_to_the_end(tmp_path, capsys):
    """The floor leaves an ordinary 64 px image of a 3.5 m arena (18 px/m) alone: the mission is flown."""
    argv = _run(tmp_path, "--max-time-s", "20", image=_image(tmp_path, 64))
    assert main(["-q", *argv]) == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "out" / "mission.json").read_text())["success"] is True


def test_eval_planner_astar_still_takes_seed_for_the_movingai_pairs(tmp_path):
    """``--seed`` draws the MovingAI pairs: with A* it is used, so it is not refused."""
    argv = _movingai(tmp_path, _octile(64), "version 1\n0\tm.map\t64\t64\t2\t2\t50\t40\t60.0\n")
    assert main(["-q", *argv, "--seed", "3"]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["aggregate"]["num_cases"] == 1


def test_there_are_at_least_fifty_cases():
    assert len(CASES) >= 50


def test_perceive_reads_arena_for_the_camera(tmp_path, capsys):
    """``perceive --image --camera pinhole:... --arena``: the arena centres the camera, so it moves the metres."""
    from impedance_diffusion.world.render import render_topview
    from impedance_diffusion.world.scenario_camera import scenario_camera
    from impedance_diffusion.world.scenario_io import load_scenario

    scenario = load_scenario(E1)
    path = tmp_path / "top.png"
    Image.fromarray(render_topview(scenario, scenario_camera(scenario, 256))).save(path)

    def pole_x_m(arena: str) -> float:
        """x of the most confident detection (the pole, 0.8-0.9: the arena's reading of this view differs
        elsewhere, a gate's posts among it)."""
        argv = [
            "-q",
            "perceive",
            "--image",
            str(path),
            "--camera",
            "pinhole:4.4,78",
            "--arena",
            arena,
            "--json",
        ]
        assert main(argv) == 0
        obstacles = json.loads(capsys.readouterr().out)["obstacles"]
        pole = max(obstacles, key=lambda o: o["confidence"])
        assert pole["class"] == "cylinder" and pole["confidence"] > 0.5
        return pole["x_m"]

    # the centre moved 1 m along x (within a pixel of the learned footprints' 128 px top view of 5.5 m)
    assert pole_x_m("5.5,3.5") - pole_x_m("3.5,3.5") == pytest.approx(1.0, abs=0.045)
