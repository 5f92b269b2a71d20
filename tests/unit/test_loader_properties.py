"""Property-based tests (Hypothesis) of the loaders and parsers: scenarios, swarm files, camera specs, path
CSVs and MovingAI maps and scenario rows.

Two properties for each: a generated valid input loads and round-trips (written and read back, it is the
same), and a generated arbitrary or mutated input either loads or fails with the package's own error (an
:class:`~impedance_diffusion.errors.ImpedanceDiffusionError`), never with another exception. A few go
through the command line: exit 0, or exit 2 with exactly one stderr line.

Kept fast for the default run: a modest number of examples each and no deadline (the first example of a
test pays for imports).
"""

from __future__ import annotations

import math
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from impedance_diffusion.assets import data_file, paper_scenarios_dir
from impedance_diffusion.backends.crazyflie.swarm_file import load_swarm_file, parse_swarm_file
from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.flight.export import parse_path_csv
from impedance_diffusion.planning.benchmarks import (
    MOVINGAI_BLOCKED,
    MOVINGAI_PASSABLE,
    read_movingai_map,
    read_movingai_scen,
)
from impedance_diffusion.validation import config_to_dict
from impedance_diffusion.world.cameras import (
    MAX_ARENA_SIDE_M,
    MIN_ARENA_SIDE_M,
    MIN_GROUND_PX_PER_M,
    ground_resolution_px_per_m,
    parse_camera_spec,
)
from impedance_diffusion.world.scenario import DEFAULT_SIZES_M, Arena, Obstacle, Scenario, SwarmSettings
from impedance_diffusion.world.scenario_io import (
    load_scenario,
    parse_scenario,
    save_scenario,
    scenario_to_dict,
)

FAST = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
# the command-line tests reuse capsys across examples: each example reads (and so empties) it first
FEW = settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

E1 = yaml.safe_load((paper_scenarios_dir() / "e1_a.yaml").read_text(encoding="utf-8"))
SWARM_EXAMPLE = yaml.safe_load(data_file("swarm_example.yaml").read_text(encoding="utf-8"))

#: Any JSON/YAML-like value: what a hostile or careless file may put in a field.
ANY_VALUE = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)


def _tmp() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="impdiff-prop-")


def _mutate(data: object, draw) -> object:
    """``data`` (nested dicts/lists) with one value somewhere replaced, one key added or one key removed."""
    if isinstance(data, dict) and data:
        key = draw(st.sampled_from(sorted(data, key=str)))
        action = draw(st.sampled_from(["replace", "descend", "drop", "add"]))
        out = dict(data)
        if action == "drop":
            del out[key]
        elif action == "add":
            out[draw(st.text(min_size=1, max_size=10))] = draw(ANY_VALUE)
        elif action == "descend" and isinstance(data[key], dict | list):
            out[key] = _mutate(data[key], draw)
        else:
            out[key] = draw(ANY_VALUE)
        return out
    if isinstance(data, list) and data:
        index = draw(st.integers(0, len(data) - 1))
        out_list = list(data)
        out_list[index] = _mutate(data[index], draw) if draw(st.booleans()) else draw(ANY_VALUE)
        return out_list
    return draw(ANY_VALUE)


@st.composite
def mutated(draw, base: dict) -> object:
    return _mutate(base, draw)


# --- scenarios ---------------------------------------------------------------------------------------------

NAMES = st.text(alphabet=string.ascii_letters + string.digits + "_- .éü中", min_size=1, max_size=24).filter(
    lambda s: s.strip() == s and s
)


@st.composite
def scenarios(draw) -> Scenario:
    """A valid scenario: obstacles in the upper half, start and goal low, the swarm's defaults."""
    width_m = draw(st.floats(2.0, 30.0))
    height_m = draw(st.floats(2.0, 30.0))
    altitude_m = draw(st.floats(0.3, 3.0))
    obstacles = []
    for i in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["cylinder", "human", "chair", "wall", "trolley"]))
        if kind in ("cylinder", "human"):
            sizes = {"radius_m": draw(st.floats(0.05, 0.3))}
            margin_m = sizes["radius_m"]
        else:
            sizes = {"length_m": draw(st.floats(0.1, 0.8)), "width_m": draw(st.floats(0.1, 0.8))}
            margin_m = math.hypot(sizes["length_m"], sizes["width_m"]) / 2
        x_m = draw(st.floats(margin_m + 0.01, width_m - margin_m - 0.01))
        y_m = draw(st.floats(height_m / 2, height_m - margin_m - 0.01))
        obstacles.append(Obstacle(f"o{i}", kind, x_m, y_m, **(DEFAULT_SIZES_M[kind] | sizes)))
    start_m = (draw(st.floats(0.3, width_m / 2 - 0.3)), height_m * 0.15)
    goal_m = (draw(st.floats(width_m / 2 + 0.3, width_m - 0.3)), height_m * 0.15)
    swarm = SwarmSettings(draw(st.integers(0, 4)))
    return Scenario(
        draw(NAMES), Arena(width_m, height_m, altitude_m), tuple(obstacles), start_m, goal_m, swarm
    )


@FAST
@given(scenarios())
def test_a_valid_scenario_round_trips_through_its_yaml_file(scenario):
    with _tmp() as folder:
        path = Path(folder) / "s.yaml"
        save_scenario(scenario, path)
        loaded = load_scenario(path)
    assert scenario_to_dict(loaded) == scenario_to_dict(scenario)


@FAST
@given(mutated(E1))
def test_a_mutated_scenario_loads_or_is_the_packages_error(data):
    try:
        scenario = parse_scenario(data, "mutated.yaml")
    except ImpedanceDiffusionError as exc:
        assert str(exc).startswith("mutated.yaml") and "\n" not in str(exc)
        return
    assert parse_scenario(scenario_to_dict(scenario), "again.yaml") == scenario


@FAST
@given(st.binary(max_size=600) | st.text(max_size=600).map(str.encode))
def test_any_bytes_as_a_scenario_file_load_or_are_the_packages_error(content):
    with _tmp() as folder:
        path = Path(folder) / "s.yaml"
        path.write_bytes(content)
        try:
            load_scenario(path)
        except ImpedanceDiffusionError as exc:
            assert "\n" not in str(exc)


# --- swarm files -------------------------------------------------------------------------------------------


@st.composite
def swarm_files(draw) -> dict:
    """A valid swarm file mapping: 1 to 6 drones 0.5 m apart inside a 3.5 m arena, random settings."""
    count = draw(st.integers(1, 6))
    spots = draw(st.lists(st.sampled_from(range(36)), min_size=count, max_size=count, unique=True))
    drones = [
        {
            "name": f"cf{i}",
            "uri": f"radio://0/80/2M/E7E7E7E7{i:02X}",
            "initial_position_m": [0.5 + 0.5 * (spot % 6), 0.5 + 0.5 * (spot // 6)],
        }
        for i, spot in enumerate(spots)
    ]
    data: dict = {"drones": drones, "leader": draw(st.sampled_from([d["name"] for d in drones]))}
    data["flight_altitude_m"] = draw(st.floats(0.3, 2.0))
    data["yaw_rad"] = draw(st.floats(-3.0, 3.0))
    data["move_speed_m_s"] = draw(st.floats(0.1, 1.0))
    data["pose_log_period_ms"] = draw(st.sampled_from([10, 20, 50, 100]))
    return data


def _swarm_to_yaml_mapping(swarm) -> dict:
    data = config_to_dict(swarm)
    data["leader"] = swarm.drones[0].name
    return data


@FAST
@given(swarm_files())
def test_a_valid_swarm_file_loads_and_round_trips(data):
    with _tmp() as folder:
        path = Path(folder) / "swarm.yaml"
        path.write_text(yaml.safe_dump(data), encoding="utf-8")
        swarm = load_swarm_file(path)
        assert swarm.drones[0].name == data["leader"]
        assert sorted(d.name for d in swarm.drones) == sorted(d["name"] for d in data["drones"])
        for drone in data["drones"]:
            loaded = next(d for d in swarm.drones if d.name == drone["name"])
            assert list(loaded.initial_position_m) == pytest.approx(drone["initial_position_m"])
        path.write_text(yaml.safe_dump(_swarm_to_yaml_mapping(swarm)), encoding="utf-8")
        assert load_swarm_file(path) == swarm


@FAST
@given(mutated(SWARM_EXAMPLE))
def test_a_mutated_swarm_file_loads_or_is_the_packages_error(data):
    try:
        parse_swarm_file(data, "swarm.yaml")
    except ImpedanceDiffusionError as exc:
        assert "swarm.yaml" in str(exc) and "\n" not in str(exc)


# --- camera specs ------------------------------------------------------------------------------------------

NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1e7, 1e7).map(lambda v: f"{v:g}"),
    st.sampled_from(["0", "-0", "1e308", "1e-308", "nan", "inf", "", " ", "3.5.1", "0x10", "1_000"]),
)
CAMERA_SPECS = st.one_of(
    st.builds(lambda a, b: f"ortho:{a},{b}", NUMBER_TEXT, NUMBER_TEXT),
    st.builds(lambda a, b: f"pinhole:{a},{b}", NUMBER_TEXT, NUMBER_TEXT),
    st.builds(lambda a, b: f"ortho:{a:.3f},{b:.3f}", st.floats(0.1, 50.0), st.floats(0.1, 50.0)),
    st.builds(lambda a, b: f"pinhole:{a:.3f},{b:.2f}", st.floats(0.5, 20.0), st.floats(1.0, 179.9)),
    st.text(max_size=30),
    st.builds(
        lambda k, r: f"{k}:{r}",
        st.sampled_from(["ortho", "pinhole", "fisheye", "ORTHO", ""]),
        st.text(max_size=20),
    ),
)
IMAGE_SIDES = st.integers(1, 4096)


@FAST
@given(CAMERA_SPECS, IMAGE_SIDES, IMAGE_SIDES)
def test_a_camera_spec_makes_a_camera_that_sees_the_arena_sharply_or_is_the_packages_error(text, w_px, h_px):
    try:
        camera, arena_m = parse_camera_spec(text, w_px, h_px)
    except ImpedanceDiffusionError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 300
        return
    assert (camera.width_px, camera.height_px) == (w_px, h_px)
    assert all(MIN_ARENA_SIDE_M <= side <= MAX_ARENA_SIDE_M for side in arena_m)
    assert ground_resolution_px_per_m(camera, arena_m) >= MIN_GROUND_PX_PER_M
    centre_px = np.array([[(w_px - 1) / 2, (h_px - 1) / 2]])
    back_px = camera.metres_to_pixels(camera.pixels_to_metres(centre_px))
    np.testing.assert_allclose(back_px, centre_px, atol=1e-6 * max(w_px, h_px))


@FAST
@given(st.floats(0.6, 100.0), st.floats(0.6, 100.0), IMAGE_SIDES, IMAGE_SIDES)
def test_an_ortho_camera_is_refused_exactly_below_the_resolution_floor(width_m, height_m, w_px, h_px):
    """``ortho:W,H`` on a W_PX x H_PX image sees the arena at sqrt(W_PX / W * H_PX / H) px/m."""
    expected = math.sqrt(w_px / width_m * h_px / height_m)
    assume(abs(expected - MIN_GROUND_PX_PER_M) > 1e-6 * MIN_GROUND_PX_PER_M)
    try:
        camera, arena_m = parse_camera_spec(f"ortho:{width_m!r},{height_m!r}", w_px, h_px)
    except ImpedanceDiffusionError as exc:
        assert expected < MIN_GROUND_PX_PER_M, (expected, str(exc))
        assert "px/m" in str(exc)
        return
    assert expected >= MIN_GROUND_PX_PER_M
    assert ground_resolution_px_per_m(camera, arena_m) == pytest.approx(expected, rel=1e-6)


# --- path CSVs ---------------------------------------------------------------------------------------------

COORD = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@FAST
@given(
    st.lists(st.tuples(COORD, COORD, st.floats(0.0, 10.0)), min_size=2, max_size=30),
    st.booleans(),
    st.booleans(),
    st.sampled_from(["\n", "\r\n"]),
)
def test_a_path_csv_round_trips_with_or_without_bom_extra_columns_and_crlf(rows, bom, extra, newline):
    header = "x_m,y_m,z_m" + (",u_px,v_px" if extra else "")
    body = [f"{x!r},{y!r},{z!r}" + (",1.5,2.5" if extra else "") for x, y, z in rows]
    text = ("\ufeff" if bom else "") + newline.join(["# a comment", header, *body]) + newline
    with _tmp() as folder:
        path = Path(folder) / "path.csv"
        path.write_bytes(text.encode("utf-8"))
        from impedance_diffusion.cli.export import read_text

        parsed = parse_path_csv(read_text(path), str(path))
    np.testing.assert_array_equal(parsed, np.array(rows, float))


@FAST
@given(st.text(max_size=400))
def test_any_text_as_a_path_csv_parses_or_is_the_packages_error(text):
    try:
        path = parse_path_csv(text, "path.csv")
    except ImpedanceDiffusionError as exc:
        assert str(exc).startswith("path.csv") and "\n" not in str(exc)
        return
    assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2 and np.isfinite(path).all()


# --- MovingAI maps and scenario rows -----------------------------------------------------------------------


@st.composite
def grids(draw) -> np.ndarray:
    height = draw(st.integers(1, 24))
    width = draw(st.integers(1, 24))
    cells = draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width))
    return np.array(cells, bool).reshape(height, width)


def _map_text(grid: np.ndarray, draw) -> str:
    free, blocked = sorted(MOVINGAI_PASSABLE), sorted(MOVINGAI_BLOCKED)
    rows = [
        "".join(draw(st.sampled_from(blocked if cell else free)) for cell in row) for row in grid
    ]
    return f"type octile\nheight {grid.shape[0]}\nwidth {grid.shape[1]}\nmap\n" + "\n".join(rows) + "\n"


@FAST
@given(grids(), st.data())
def test_a_movingai_map_round_trips(grid, data):
    with _tmp() as folder:
        path = Path(folder) / "g.map"
        path.write_text(_map_text(grid, data.draw), encoding="ascii")
        loaded = read_movingai_map(path)
    np.testing.assert_array_equal(loaded.occupied, grid)


@FAST
@given(st.text(alphabet=string.printable, max_size=300) | st.binary(max_size=300).map(lambda b: b.decode("latin-1")))
def test_any_text_as_a_movingai_map_reads_or_is_the_packages_error(text):
    with _tmp() as folder:
        path = Path(folder) / "g.map"
        path.write_bytes(text.encode("latin-1", errors="replace"))
        try:
            grid = read_movingai_map(path)
        except ImpedanceDiffusionError as exc:
            assert "\n" not in str(exc)
            return
    assert grid.occupied.dtype == bool and grid.occupied.size >= 1


SCEN_ROW = st.tuples(
    st.integers(0, 9),
    st.integers(-3, 40),
    st.integers(-3, 40),
    st.integers(-3, 40),
    st.integers(-3, 40),
    st.floats(0.0, 100.0),
)


@FAST
@given(st.lists(SCEN_ROW, min_size=1, max_size=8), st.integers(1, 32), st.integers(1, 32))
def test_movingai_scen_rows_inside_the_map_round_trip_and_the_others_are_one_line(rows, width, height):
    lines = ["version 1"] + [
        f"{b}\tg.map\t{width}\t{height}\t{sx}\t{sy}\t{gx}\t{gy}\t{length!r}" for b, sx, sy, gx, gy, length in rows
    ]
    inside = all(0 <= x < width and 0 <= y < height for _, sx, sy, gx, gy, _ in rows for x, y in ((sx, sy), (gx, gy)))
    with _tmp() as folder:
        path = Path(folder) / "g.map.scen"
        path.write_text("\n".join(lines) + "\n", encoding="ascii")
        try:
            loaded = read_movingai_scen(path)
        except ImpedanceDiffusionError as exc:
            assert not inside, str(exc)
            assert "outside" in str(exc) and "\n" not in str(exc)
            return
    assert inside
    assert [(r.bucket, *r.start_xy, *r.goal_xy, r.optimal_length) for r in loaded] == [
        (b, sx, sy, gx, gy, length) for b, sx, sy, gx, gy, length in rows
    ]


# --- through the command line: exit 0, or exit 2 with one line ---------------------------------------------


def _cli(argv: list[str], capsys) -> tuple[int, list[str]]:
    from impedance_diffusion.cli.main import main

    capsys.readouterr()
    code = main(["-q", *argv])
    return code, capsys.readouterr().err.splitlines()


@FEW
@given(content=st.binary(max_size=400) | mutated(E1).map(lambda d: yaml.safe_dump(d).encode()))
def test_scenario_validate_on_generated_files_is_exit_0_or_one_line(content, capsys):
    with _tmp() as folder:
        path = Path(folder) / "s.yaml"
        path.write_bytes(content)
        code, lines = _cli(["scenario", "validate", str(path)], capsys)
    assert code in (0, 2)
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("impdiff: error: "), lines


@FEW
@given(text=st.text(alphabet="x_myz,.0123456789-\n#e", max_size=200))
def test_export_on_generated_csvs_is_exit_0_or_one_line(text, capsys):
    with _tmp() as folder:
        path = Path(folder) / "path.csv"
        path.write_text(text, encoding="utf-8")
        code, lines = _cli(["export", str(path), "--out", str(Path(folder) / "t.csv")], capsys)
    assert code in (0, 2)
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("impdiff: error: "), lines


@FEW
@given(spec=CAMERA_SPECS)
def test_perceive_with_a_generated_camera_spec_is_exit_0_or_one_line(spec, capsys, image_64_px):
    # "--camera=SPEC": a spec that starts with "-" is otherwise read by argparse as an option
    code, lines = _cli(["perceive", "--image", image_64_px, f"--camera={spec}"], capsys)
    assert code in (0, 2)
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("impdiff: error: "), lines


@pytest.fixture(scope="module")
def image_64_px(tmp_path_factory) -> str:
    from PIL import Image

    path = tmp_path_factory.mktemp("img") / "top.png"
    Image.fromarray(np.full((64, 64, 3), 255, np.uint8)).save(path)
    return str(path)
