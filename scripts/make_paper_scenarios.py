"""Write the paper's eight scenario types (E1-E8) and their 20 configurations into the package.

They go to src/impedance_diffusion/scenarios/paper/ and ship as package data; ``scenarios/paper`` at the
repository root links there.

Layouts follow Table III of the paper (the obstacles each experiment names) in a 3.5 x 3.5 m arena, laid out so
that the A* path is 2.0-2.5 m long as in the paper. Run: python scripts/make_paper_scenarios.py
"""

from __future__ import annotations

from pathlib import Path

import yaml

from impedance_diffusion.planning.metrics import path_length_m
from impedance_diffusion.planning.scenario_planning import reference_plan
from impedance_diffusion.world.scenario_io import parse_scenario, save_scenario

OUT = Path(__file__).resolve().parents[1] / "src" / "impedance_diffusion" / "scenarios" / "paper"
ARENA = {"width_m": 3.5, "height_m": 3.5, "altitude_m": 1.0}


def cyl(name, x, y, r=0.10):
    return {"name": name, "kind": "cylinder", "x_m": x, "y_m": y, "radius_m": r, "height_m": 2.0}


def gate(name, x, y, yaw=0.0, opening=0.8):
    return {
        "name": name,
        "kind": "gate",
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "opening_m": opening,
        "post_radius_m": 0.05,
        "height_m": 1.6,
    }


def chair(name, x, y, yaw=0.0):
    return {
        "name": name,
        "kind": "chair",
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "length_m": 0.45,
        "width_m": 0.45,
        "height_m": 0.9,
    }


def trolley(name, x, y, yaw=0.0):
    return {
        "name": name,
        "kind": "trolley",
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "length_m": 0.8,
        "width_m": 0.5,
        "height_m": 1.0,
    }


def human(name, x, y, walk=None, speed=0.4, loop=True):
    item = {"name": name, "kind": "human", "x_m": x, "y_m": y, "radius_m": 0.25, "height_m": 1.75}
    if walk is not None:
        item["motion"] = {"waypoints_m": [list(p) for p in walk], "speed_m_s": speed, "loop": loop}
    return item


S, G = [0.7, 1.75], [2.8, 1.75]
S2, G2 = [0.8, 1.75], [2.7, 1.75]
CONFIGS = [
    # (file stem, type, dynamic, description, obstacles, start, goal)
    (
        "e1_a",
        "E1",
        "cylinder and gate, gate on the line",
        [gate("gate", 1.35, 1.75), cyl("pole", 2.15, 1.65)],
        S,
        G,
    ),
    (
        "e1_b",
        "E1",
        "cylinder and gate, offset gate",
        [gate("gate", 1.5, 2.05, 0.25), cyl("pole", 2.25, 1.55, 0.12)],
        [0.7, 1.5],
        [2.85, 2.1],
    ),
    (
        "e2_a",
        "E2",
        "two cylinders and a gate",
        [cyl("pole_1", 1.2, 1.6), gate("gate", 1.85, 1.8), cyl("pole_2", 2.45, 1.95)],
        S,
        G,
    ),
    (
        "e2_b",
        "E2",
        "two cylinders flanking the route, then a gate",
        [cyl("pole_1", 1.3, 2.0), cyl("pole_2", 1.5, 1.45), gate("gate", 2.3, 1.75, 0.0, 0.9)],
        S,
        G,
    ),
    (
        "e3_a",
        "E3",
        "cylinder, gate and chair",
        [cyl("pole", 1.2, 1.8), gate("gate", 1.8, 1.75), chair("chair", 2.4, 1.6, 0.4)],
        S,
        G,
    ),
    (
        "e3_b",
        "E3",
        "chair, gate and cylinder, cluttered",
        [chair("chair", 1.25, 1.95, 0.2), gate("gate", 1.9, 1.65), cyl("pole", 2.45, 1.9, 0.12)],
        S,
        G,
    ),
    (
        "e4_a",
        "E4",
        "chair and trolley",
        [chair("chair", 1.4, 1.8, 0.3), trolley("trolley", 2.05, 1.6, 1.2)],
        [0.85, 1.75],
        [2.6, 1.75],
    ),
    (
        "e4_b",
        "E4",
        "trolley then chair",
        [trolley("trolley", 1.45, 1.9, 0.2), chair("chair", 2.05, 1.6, -0.5)],
        [0.9, 1.75],
        [2.55, 1.75],
    ),
    (
        "e4_c",
        "E4",
        "chair and trolley, diagonal route",
        [chair("chair", 1.35, 1.35), trolley("trolley", 2.0, 1.9, 0.8)],
        [0.95, 1.1],
        [2.45, 2.65],
    ),
    (
        "e5_a",
        "E5",
        "five cylinders, sparse",
        [
            cyl("pole_1", 1.1, 1.75),
            cyl("pole_2", 1.5, 2.3),
            cyl("pole_3", 1.7, 1.3),
            cyl("pole_4", 2.1, 1.9),
            cyl("pole_5", 2.5, 1.5),
        ],
        S,
        G,
    ),
    (
        "e5_b",
        "E5",
        "five cylinders, cluttered",
        [
            cyl("pole_1", 1.2, 1.9),
            cyl("pole_2", 1.4, 1.45),
            cyl("pole_3", 1.8, 1.75),
            cyl("pole_4", 2.2, 2.05),
            cyl("pole_5", 2.3, 1.45),
        ],
        S2,
        G2,
    ),
    (
        "e5_c",
        "E5",
        "five cylinders in a slalom",
        [
            cyl("pole_1", 1.1, 1.6),
            cyl("pole_2", 1.45, 1.95),
            cyl("pole_3", 1.8, 1.6),
            cyl("pole_4", 2.15, 1.95),
            cyl("pole_5", 2.5, 1.75, 0.08),
        ],
        S2,
        G2,
    ),
    (
        "e6_a",
        "E6",
        "four cylinders and a standing human",
        [
            cyl("pole_1", 1.15, 1.5),
            cyl("pole_2", 1.3, 2.15),
            human("person", 1.85, 1.75),
            cyl("pole_3", 2.4, 1.35),
            cyl("pole_4", 2.45, 2.2),
        ],
        S2,
        G2,
    ),
    (
        "e6_b",
        "E6",
        "four cylinders and a human, cluttered",
        [
            cyl("pole_1", 1.1, 1.9),
            cyl("pole_2", 1.5, 1.4),
            human("person", 2.0, 2.1),
            cyl("pole_3", 2.2, 1.35),
            cyl("pole_4", 2.55, 2.1),
        ],
        S,
        G,
    ),
    (
        "e6_c",
        "E6",
        "four cylinders and a human beside the route",
        [
            cyl("pole_1", 1.2, 1.75),
            cyl("pole_2", 1.7, 2.25),
            human("person", 1.9, 1.3),
            cyl("pole_3", 2.3, 1.95),
            cyl("pole_4", 2.6, 1.45),
        ],
        S,
        G,
    ),
    (
        "e7_a",
        "E7",
        "a human walking across the route and a chair",
        [chair("chair", 1.3, 1.95, 0.3), human("person", 2.1, 2.9, [[2.1, 0.6]], 0.35)],
        S,
        G,
    ),
    (
        "e7_b",
        "E7",
        "a human walking across near the goal and a chair",
        [chair("chair", 1.7, 1.55, -0.3), human("person", 2.35, 0.6, [[2.35, 2.9]], 0.4)],
        S,
        G,
    ),
    (
        "e8_a",
        "E8",
        "two humans walking across",
        [human("person_1", 1.4, 2.9, [[1.4, 0.6]], 0.35), human("person_2", 2.3, 0.6, [[2.3, 2.9]], 0.35)],
        S,
        G,
    ),
    (
        "e8_b",
        "E8",
        "two humans walking the same way",
        [human("person_1", 1.3, 0.6, [[1.3, 2.9]], 0.3), human("person_2", 2.2, 0.6, [[2.2, 2.9]], 0.45)],
        S,
        G,
    ),
    (
        "e8_c",
        "E8",
        "two humans, one standing, one walking",
        [human("person_1", 1.6, 2.15), human("person_2", 2.3, 2.9, [[2.3, 0.6]], 0.4)],
        S,
        G,
    ),
]


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    index = []
    for stem, kind, description, obstacles, start, goal in CONFIGS:
        data = {
            "name": stem.upper(),
            "description": f"{kind}: {description}",
            "arena": ARENA,
            "start_m": start,
            "goal_m": goal,
            "swarm": {"num_followers": 2},
            "obstacles": obstacles,
        }
        scenario = parse_scenario(data, f"{stem}.yaml")
        length = path_length_m(reference_plan(scenario).path_m)
        print(f"{stem}: A* {length:.2f} m, dynamic={scenario.is_dynamic}")
        save_scenario(scenario, OUT / f"{stem}.yaml")
        index.append(
            {
                "file": f"{stem}.yaml",
                "type": kind,
                "dynamic": scenario.is_dynamic,
                "astar_length_m": round(length, 3),
            }
        )
    header = "# The paper's 20 experimental configurations (Table III scenario types E1-E8).\n"
    (OUT / "index.yaml").write_text(header + yaml.safe_dump({"configurations": index}, sort_keys=False))


if __name__ == "__main__":
    main()
