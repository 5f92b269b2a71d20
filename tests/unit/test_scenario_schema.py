"""The scenario JSON Schema: generated from the loader's own field tables, and it agrees with the loader."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import pytest
import yaml

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.world.scenario import (
    DEFAULT_SIZES_M,
    OBSTACLE_KINDS,
    Arena,
    Motion,
    Obstacle,
    Scenario,
    SwarmSettings,
)
from impedance_diffusion.world.scenario_fields import SECTIONS
from impedance_diffusion.world.scenario_io import load_scenario, parse_scenario
from impedance_diffusion.world.scenario_schema import (
    field_table_markdown,
    index_json_schema,
    scenario_json_schema,
    scenario_json_schema_text,
    size_table_markdown,
)

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[2]
SCENARIO_FILES = sorted(p for p in (ROOT / "scenarios").rglob("*.yaml") if p.name != "index.yaml")
INDEX_FILES = sorted((ROOT / "scenarios").rglob("index.yaml"))
FULL_EXAMPLE = ROOT / "scenarios" / "examples" / "full_example.yaml"
DATACLASS_OF_SECTION = {
    "scenario": Scenario,
    "arena": Arena,
    "motion": Motion,
    "swarm": SwarmSettings,
    "obstacle": Obstacle,
}


def _validator(schema: dict):
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _properties(schema: dict, section: str) -> dict:
    if section == "scenario":
        return schema["properties"]
    return schema["$defs"][section]["properties"]


def _obstacle_properties(schema: dict) -> set[str]:
    return {key for kind in OBSTACLE_KINDS for key in schema["$defs"][f"obstacle_{kind}"]["properties"]}


def test_scenario_files_exist():
    assert len(SCENARIO_FILES) >= 21  # the 20 paper configurations and the full example
    assert FULL_EXAMPLE in SCENARIO_FILES
    assert INDEX_FILES


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_scenario_file_is_valid_for_schema_and_loader(path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    errors = [e.message for e in _validator(scenario_json_schema()).iter_errors(data)]
    assert errors == []
    load_scenario(path)


@pytest.mark.parametrize("path", INDEX_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_index_is_valid_and_lists_existing_scenarios(path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert [e.message for e in _validator(index_json_schema()).iter_errors(data)] == []
    for entry in data["configurations"]:
        scenario = load_scenario(path.parent / entry["file"])
        if "dynamic" in entry:
            assert scenario.is_dynamic == entry["dynamic"], entry["file"]


def test_the_index_schema_rejects_a_scenario_and_a_bad_entry():
    validator = _validator(index_json_schema())
    assert not validator.is_valid(yaml.safe_load(SCENARIO_FILES[0].read_text()))
    assert not validator.is_valid({"configurations": [{"file": "e1_a.yaml"}]})  # no type


BASE = yaml.safe_load(FULL_EXAMPLE.read_text(encoding="utf-8"))


def _mutated(path: tuple, value) -> dict:
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def _index_of(kind: str) -> int:
    return next(i for i, o in enumerate(BASE["obstacles"]) if o["kind"] == kind)


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("obstacles", 0, "kind"), "sofa"),  # unknown class
        (("arena", "width_m"), float("nan")),
        (("arena", "height_m"), float("inf")),
        (("obstacles", 0, "x_m"), float("-inf")),
        (("obstacles", 0, "radius_m"), -0.1),  # out of range
        (("obstacles", 0, "radius_m"), 0),
        (("obstacles", _index_of("human"), "motion", "speed_m_s"), 5.5),
        (("swarm", "num_followers"), 65),
        (("swarm", "num_followers"), -1),
        (("obstacles", 0, "color_rgb"), [256, 0, 0]),
        (("arena", "colour"), "red"),  # unknown keys
        (("bogus",), 1),
        (("obstacles", 0, "opening_m"), 0.5),  # a gate's size key on a cylinder
        (("obstacles", _index_of("human"), "motion", "waypoints_m"), []),
        (("start_m",), [1.0]),
        (("obstacles", _index_of("human"), "motion", "loop"), "yes"),
        (("swarm", "num_followers"), True),
    ],
)
def test_what_the_loader_rejects_the_schema_rejects(path, value):
    data = _mutated(path, value)
    with pytest.raises(ConfigError):
        parse_scenario(data, "bad.yaml")
    assert not _validator(scenario_json_schema()).is_valid(data)


@pytest.mark.parametrize("key", ["arena", "start_m", "goal_m"])
def test_required_keys_are_required_by_both(key):
    data = copy.deepcopy(BASE)
    del data[key]
    with pytest.raises(ConfigError, match="required key is missing"):
        parse_scenario(data, "bad.yaml")
    assert not _validator(scenario_json_schema()).is_valid(data)


@pytest.mark.parametrize("section", sorted(DATACLASS_OF_SECTION))
def test_schema_lists_exactly_the_dataclass_fields(section):
    schema = scenario_json_schema()
    expected = {f.name for f in dataclasses.fields(DATACLASS_OF_SECTION[section])}
    listed = _obstacle_properties(schema) if section == "obstacle" else set(_properties(schema, section))
    assert listed == expected


@pytest.mark.parametrize("kind", OBSTACLE_KINDS)
def test_each_class_takes_its_own_size_keys_with_the_model_defaults(kind):
    props = scenario_json_schema()["$defs"][f"obstacle_{kind}"]["properties"]
    common = {spec.name for spec in SECTIONS["obstacle"]}
    assert set(props) - common == set(DEFAULT_SIZES_M[kind])
    for key, default in DEFAULT_SIZES_M[kind].items():
        assert props[key]["default"] == default
        assert props[key]["exclusiveMinimum"] == 0


@pytest.mark.parametrize("section", ["arena", "motion", "swarm", "obstacle", "scenario"])
def test_schema_defaults_are_the_dataclass_defaults(section):
    schema = scenario_json_schema()
    props = (
        _properties(schema, section) if section != "obstacle" else _properties(schema, "obstacle_cylinder")
    )
    sizes = {key for sizes in DEFAULT_SIZES_M.values() for key in sizes}  # per class, tested above
    checked = 0
    for f in dataclasses.fields(DATACLASS_OF_SECTION[section]):
        if f.default is dataclasses.MISSING or f.name in sizes:  # required, or a default_factory
            continue
        if "default" in props.get(f.name, {}):
            assert props[f.name]["default"] == f.default, f.name
            checked += 1
    assert checked >= 1


def test_schema_text_is_the_schema_and_draft_2020_12():
    schema = json.loads(scenario_json_schema_text())
    assert schema == scenario_json_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_full_example_uses_every_optional_field_and_every_class():
    obstacles = BASE["obstacles"]
    assert {o["kind"] for o in obstacles} == set(OBSTACLE_KINDS)
    for section, mapping in (("scenario", BASE), ("arena", BASE["arena"]), ("swarm", BASE["swarm"])):
        assert {spec.name for spec in SECTIONS[section]} <= set(mapping), section
    assert {spec.name for spec in SECTIONS["obstacle"]} <= {key for o in obstacles for key in o}
    motions = [o["motion"] for o in obstacles if "motion" in o]
    assert {m["loop"] for m in motions} == {True, False}
    for o in obstacles:  # every size key written out
        assert set(DEFAULT_SIZES_M[o["kind"]]) <= set(o), o["name"]


def test_docs_show_the_generated_field_tables():
    doc = (ROOT / "docs" / "scenario-format.md").read_text(encoding="utf-8")
    for section in SECTIONS:
        assert field_table_markdown(section) in doc, (
            f"regenerate the {section} table in docs/scenario-format.md"
        )
    assert size_table_markdown() in doc
    assert FULL_EXAMPLE.read_text(encoding="utf-8").strip() in doc


def _tiny_flight_metrics() -> dict:
    import numpy as np

    from impedance_diffusion.flight.metrics import FlightLog, compute_flight_metrics
    from impedance_diffusion.world.obstacle_field import ObstacleField

    obstacles = (Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.1),)
    pos = np.zeros((2, 2, 3))
    pos[:, 1, 1] = 0.5
    log = FlightLog(
        t_s=np.array([0.0, 0.1]),
        pos_m=pos,
        vel_m_s=np.zeros_like(pos),
        measured_pos_m=pos.copy(),
        setpoints_m=pos.copy(),
        obstacle_xy_m=np.ones((2, 1, 2)),
        human_mode=np.zeros((2, 1), bool),
        deflection_m=np.zeros((2, 1, 2)),
        pair_deflection_m=np.zeros((2, 1, 1)),
        separation_m=np.full(2, 0.5),
        active_obstacle=np.zeros(2, int),
        waypoint_index=np.zeros(2, int),
        stale=np.zeros(2, bool),
        angles_rad=np.array([np.pi / 2]),
        obstacle_names=("pole",),
        obstacle_kinds=("cylinder",),
    )
    return compute_flight_metrics(
        log,
        ObstacleField(obstacles),
        np.array([0.6]),
        0.05,
        success=False,
        failure_reason="timeout",
        time_to_goal_s=None,
        collisions=[],
        goal_m=np.array([2.0, 0.0]),
    )


def test_docs_name_every_output_file_and_key():
    from impedance_diffusion.backends.base import CollisionEvent
    from impedance_diffusion.evaluation.campaign import summarise
    from impedance_diffusion.planning.metrics import PathMetrics
    from impedance_diffusion.retrieval.database import default_parameter_table

    doc = (ROOT / "docs" / "outputs.md").read_text(encoding="utf-8")
    files = ["plan.json", "path.csv", "trajectory.csv", "metrics.json", "mission.json", "perception.json"]
    for name in [*files, "summary.json"]:
        assert f"`{name}`" in doc
    keys = set(_tiny_flight_metrics()) | {"scenario"}
    keys |= set(CollisionEvent(0.0, 0, "obstacle", "pole", "cylinder", 0.0).to_dict())
    keys |= {f.name for f in dataclasses.fields(PathMetrics)} | set(summarise([]))
    table = default_parameter_table()
    keys |= set(table.for_class(next(iter(table))).to_dict())
    missing = sorted(k for k in keys if f"`{k}`" not in doc)
    assert missing == [], f"document these keys in docs/outputs.md: {missing}"


def test_cli_prints_and_writes_the_schema(tmp_path, capsys):
    from impedance_diffusion.cli.main import main

    assert main(["scenario", "schema"]) == 0
    assert json.loads(capsys.readouterr().out) == scenario_json_schema()
    out = tmp_path / "scenario.schema.json"
    assert main(["scenario", "schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == scenario_json_schema()
