"""The impedance database: Table I values, conservative set, validation and user extensions."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import math
import textwrap

import pytest
import yaml

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.retrieval.database import (
    default_database_path,
    default_parameter_table,
    load_database,
    parse_database,
)
from impedance_diffusion.retrieval.parameters import (
    UNKNOWN_CLASS,
    ImpedanceParameters,
    LinkImpedance,
    ParameterTable,
    most_cautious,
)

CLASSES = ("cylinder", "chair", "trolley", "gate", "human")
# The paper's Table I, column by column in CLASSES order.
TABLE_I = {
    "dd_mass_kg": (1, 1, 0.8, 1, 5),
    "dd_stiffness_n_per_m": (7, 7, 7, 7, 1),
    "dd_damping_ns_per_m": (3, 3, 3, 3, 2),
    "do_mass_kg": (1, 0.8, 0.8, 1.2, 1),
    "do_stiffness_n_per_m": (9, 10, 5, 8, 16),
    "do_damping_ns_per_m": (5, 5.5, 3, 5, 4),
    "separation_distance_m": (0.5, 0.5, 0.55, 0.4, 0.55),
    "obstacle_deflection_m": (0.65, 0.8, 1.2, 0.45, 1),
    "global_path_tolerance_m": (0.3, 0.4, 0.5, 0.5, 0.5),
}


def row(params: ImpedanceParameters) -> dict[str, float]:
    return {
        "dd_mass_kg": params.drone_drone.mass_kg,
        "dd_stiffness_n_per_m": params.drone_drone.stiffness_n_per_m,
        "dd_damping_ns_per_m": params.drone_drone.damping_ns_per_m,
        "do_mass_kg": params.drone_obstacle.mass_kg,
        "do_stiffness_n_per_m": params.drone_obstacle.stiffness_n_per_m,
        "do_damping_ns_per_m": params.drone_obstacle.damping_ns_per_m,
        "separation_distance_m": params.separation_distance_m,
        "obstacle_deflection_m": params.obstacle_deflection_m,
        "global_path_tolerance_m": params.global_path_tolerance_m,
    }


@pytest.fixture(scope="module")
def db():
    return load_database()


def test_default_database_is_table_one_exactly(db):
    assert db.class_names == CLASSES
    assert db.version == "1.0.0"
    table = db.parameter_table()
    for i, name in enumerate(CLASSES):
        values = row(table[name])
        for key, column in TABLE_I.items():
            assert values[key] == column[i], (name, key)
    assert [table[name].soft for name in CLASSES] == [False, False, False, False, True]


def test_every_class_has_several_descriptions_and_scenarios_are_consistent(db):
    for entry in db.classes:
        assert len(entry.descriptions) >= 8, entry.name
    assert db.scenarios, "mixed-scene entries are expected"
    for scenario in db.scenarios:
        assert len(scenario.classes) >= 2 and set(scenario.classes) <= set(CLASSES)
    assert any(s.classes == ("cylinder", "gate") for s in db.scenarios)


def test_conservative_set_is_the_documented_rule(db):
    c = db.conservative
    assert not db.conservative_explicit
    assert (c.drone_drone.mass_kg, c.drone_drone.stiffness_n_per_m, c.drone_drone.damping_ns_per_m) == (
        5,
        1,
        2,
    )
    assert (
        c.drone_obstacle.mass_kg,
        c.drone_obstacle.stiffness_n_per_m,
        c.drone_obstacle.damping_ns_per_m,
    ) == (
        1.2,
        16,
        5.5,
    )
    assert (c.separation_distance_m, c.obstacle_deflection_m, c.global_path_tolerance_m) == (0.55, 1.2, 0.5)
    assert c.soft is True
    for entry in db.classes:  # at least as cautious as every known class
        p = entry.params
        assert c.obstacle_deflection_m >= p.obstacle_deflection_m
        assert c.separation_distance_m >= p.separation_distance_m
        assert c.drone_obstacle.stiffness_n_per_m >= p.drone_obstacle.stiffness_n_per_m
        assert c.drone_drone.stiffness_n_per_m <= p.drone_drone.stiffness_n_per_m
    # the formation link is a validated triple, not an elementwise mix (m=5, k=7, d=3 would have zeta 0.25)
    assert c.drone_drone.damping_ratio == pytest.approx(2 / (2 * math.sqrt(5)))


def test_parameter_table_lookup_and_fallback(db):
    table = db.parameter_table()
    assert len(table) == 5 and table.classes == CLASSES and table.version == "1.0.0"
    assert table.for_class(" Chair ") is table["chair"]
    assert table.for_class("dog") is table.conservative
    assert table.for_class(UNKNOWN_CLASS) is table.conservative
    assert table.is_known("HUMAN") and not table.is_known("unknown")
    assert default_parameter_table()["gate"] == table["gate"]
    with pytest.raises(KeyError):
        table["dog"]
    with pytest.raises(ConfigError, match="reserved"):
        ParameterTable({"unknown": table["chair"]})
    with pytest.raises(ConfigError, match="lower-case"):
        ParameterTable({"Chair": table["chair"]})


def test_link_and_parameter_validation():
    link = LinkImpedance(1, 7, 3)
    assert link.damping_ratio == pytest.approx(3 / (2 * math.sqrt(7)))
    assert link.natural_frequency_rad_s == pytest.approx(math.sqrt(7))
    for bad in (0, -1, math.nan, math.inf, True, "7"):
        with pytest.raises(ConfigError, match="stiffness_n_per_m"):
            LinkImpedance(1, bad, 3)
    with pytest.raises(ConfigError, match="obstacle_deflection_m"):
        ImpedanceParameters(link, link, 0.5, -0.1, 0.3)
    with pytest.raises(ConfigError, match="drone_obstacle"):
        ImpedanceParameters(link, (1, 2, 3), 0.5, 0.5, 0.3)
    with pytest.raises(ConfigError):
        most_cautious({})


def test_content_hash_is_stable_and_tracks_every_change(db):
    assert load_database().content_hash == db.content_hash
    data = yaml.safe_load(default_database_path().read_text())
    data["classes"][1]["descriptions"].append("a high chair")
    assert parse_database(data, "x.yaml").content_hash != db.content_hash
    data = yaml.safe_load(default_database_path().read_text())
    data["classes"][4]["drone_obstacle"]["stiffness_n_per_m"] = 15
    assert parse_database(data, "x.yaml").content_hash != db.content_hash


MINIMAL = """\
version: "u1"
classes:
  - name: traffic_cone
    drone_drone: {mass_kg: 1, stiffness_n_per_m: 7, damping_ns_per_m: 3}
    drone_obstacle: {mass_kg: 1, stiffness_n_per_m: 9, damping_ns_per_m: 5}
    separation_distance_m: 0.5
    obstacle_deflection_m: 2.0
    global_path_tolerance_m: 0.3
    descriptions: ["a traffic cone", "an orange cone"]
"""


def write(tmp_path, text, name="user_db.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_user_file_extends_the_default(tmp_path):
    path = write(tmp_path, MINIMAL)
    db = load_database(path)
    assert db.class_names == (*CLASSES, "traffic_cone")
    assert db.version == "1.0.0+u1"
    assert len(db.sources) == 2 and str(path) in db.sources
    table = db.parameter_table()
    assert table["traffic_cone"].obstacle_deflection_m == 2.0
    assert table.conservative.obstacle_deflection_m == 2.0  # derived over the merged classes
    assert table["traffic_cone"].soft is False  # the default when 'soft' is not given
    alone = load_database(path, extend=False)
    assert alone.class_names == ("traffic_cone",)


def test_user_file_cannot_silently_redefine_a_class(tmp_path):
    path = write(
        tmp_path,
        MINIMAL.replace("traffic_cone", "chair").replace('"a traffic cone", "an orange cone"', '"a throne"'),
    )
    with pytest.raises(ConfigError, match=r"user_db.yaml.*'classes' = 'chair'.*already defined"):
        load_database(path)
    db = load_database(path, allow_override=True)
    assert db.class_names == CLASSES
    assert db.get_class("chair").params.obstacle_deflection_m == 2.0
    assert db.get_class("chair").descriptions == ("a throne",)


def test_explicit_conservative_is_used(tmp_path):
    text = MINIMAL + textwrap.dedent("""\
        conservative:
          drone_drone: {mass_kg: 2, stiffness_n_per_m: 2, damping_ns_per_m: 2}
          drone_obstacle: {mass_kg: 2, stiffness_n_per_m: 20, damping_ns_per_m: 6}
          separation_distance_m: 0.6
          obstacle_deflection_m: 2.5
          global_path_tolerance_m: 0.6
        """)
    db = load_database(write(tmp_path, text))
    assert db.conservative_explicit and db.conservative.drone_obstacle.stiffness_n_per_m == 20
    assert db.conservative.soft is True  # default for the conservative set


def yaml_error(tmp_path, text):
    path = write(tmp_path, text, "bad.yaml")
    with pytest.raises(ConfigError) as info:
        load_database(path, extend=False)
    message = str(info.value)
    assert "bad.yaml" in message
    return message


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        ('version: "u1"', "version: 1", ["'version' = 1", "string"]),
        ('version: "u1"', 'version: "u1"\ncolour: red', ["'colour'", "unknown key"]),
        (
            "    separation_distance_m: 0.5",
            "    separation_distance_m: 0.5\n    radius_m: 1",
            ["classes[0].radius_m", "unknown key"],
        ),
        (
            "stiffness_n_per_m: 9,",
            'stiffness_n_per_m: "9",',
            ["classes[0].drone_obstacle.stiffness_n_per_m", "'9'", "number"],
        ),
        (
            "stiffness_n_per_m: 9,",
            "stiffness_n_per_m: -9,",
            ["classes[0].drone_obstacle.stiffness_n_per_m", "-9", "> 0"],
        ),
        (
            "damping_ns_per_m: 3}",
            "damping_ns_per_m: .nan}",
            ["classes[0].drone_drone.damping_ns_per_m", "nan"],
        ),
        ("    obstacle_deflection_m: 2.0", "    obstacle_deflection_m: 0", ["obstacle_deflection_m", "= 0"]),
        (
            "    obstacle_deflection_m: 2.0",
            "    obstacle_deflection_m: true",
            ["obstacle_deflection_m", "True"],
        ),
        ("    global_path_tolerance_m: 0.3\n", "", ["classes[0].global_path_tolerance_m", "required"]),
        (
            "mass_kg: 1, stiffness_n_per_m: 7,",
            "mass_kg: 1, mass_kg: 2, stiffness_n_per_m: 7,",
            ["duplicate key 'mass_kg'"],
        ),
        ("  - name: traffic_cone", "  - name: Traffic Cone", ["classes[0].name", "Traffic Cone"]),
        ("  - name: traffic_cone", "  - name: unknown", ["classes[0].name", "reserved"]),
        (
            'descriptions: ["a traffic cone", "an orange cone"]',
            "descriptions: []",
            ["classes[0].descriptions", "non-empty"],
        ),
        (
            'descriptions: ["a traffic cone", "an orange cone"]',
            'descriptions: ["a cone", "A  cone"]',
            ["traffic_cone.descriptions", "duplicate description"],
        ),
    ],
)
def test_invalid_files_name_file_field_and_value(tmp_path, old, new, fragments):
    assert old in MINIMAL
    message = yaml_error(tmp_path, MINIMAL.replace(old, new))
    for fragment in fragments:
        assert fragment in message, message


def test_duplicate_classes_scenarios_and_descriptions(tmp_path):
    entry = MINIMAL.split("classes:\n", 1)[1]
    message = yaml_error(tmp_path, MINIMAL + entry.replace('"a traffic cone", "an orange cone"', '"a pylon"'))
    assert "classes[1].name" in message and "duplicate name" in message
    scenario = 'scenarios:\n  - {name: cones, classes: [traffic_cone, chair], descriptions: ["cones"]}\n'
    message = yaml_error(tmp_path, MINIMAL + scenario)
    assert "scenarios[0].classes" in message and "'chair'" in message and "unknown class" in message
    scenario = 'scenarios:\n  - {name: cones, classes: [traffic_cone], descriptions: ["an orange cone"]}\n'
    message = yaml_error(tmp_path, MINIMAL + scenario)
    assert "duplicate description" in message and "also in 'traffic_cone'" in message


def test_unreadable_and_non_mapping_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_database(tmp_path / "missing.yaml")
    assert "must be a mapping" in yaml_error(tmp_path, "- just\n- a list\n")
    assert "invalid YAML" in yaml_error(tmp_path, "classes: [unclosed\n")
