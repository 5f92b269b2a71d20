# Impedance database: experimentally validated safe virtual impedance link and path parameters for
# drone-drone and drone-obstacle interactions, per obstacle class (ImpedanceDiffusion paper, Table I).
#
# drone_drone:    the leader-follower formation link (virtual mass kg, stiffness N/m, damping Ns/m)
# drone_obstacle: the follower-obstacle interaction link (same units)
# separation_distance_m: follower circle radius R; obstacle_deflection_m: radius inside which the
# obstacle interaction is active; global_path_tolerance_m: waypoint reached within this distance.
# max_speed_near_m_s / speed_limit_radius_m: every drone within this surface distance of an obstacle of the
# class flies at most this fast (the paper's observed speeds: about 0.6 m/s near people, 1.0-1.2 m/s near
# hard obstacles; speed-and-separation monitoring in the spirit of ISO/TS 15066). The radius is the class's
# deflection radius. min_clearance_m (optional): the smallest surface-to-surface distance a drone keeps from an
# obstacle of the class, standing or moving (people: 0.30 m); the global plan keeps it too.
#
# descriptions: texts indexed with Sentence-BERT + FAISS; a VLM's description of an obstacle is matched
# against them. scenarios: whole-scene texts for mixed scenes. ignore: phrases that name no obstacle.
#
# No `conservative` entry: the parameters for unknown obstacles are derived from the classes
# (impedance_diffusion.retrieval.parameters.most_cautious): drone-drone link of the most compliant class
# (human: 5 kg, 1 N/m, 2 Ns/m), drone-obstacle mass/stiffness/damping each the largest (1.2 kg, 16 N/m,
# 5.5 Ns/m), the largest separation (0.55 m), deflection (1.2 m) and tolerance (0.5 m), soft: true, the
# slowest speed limit (0.6 m/s) with the widest radius (1.2 m), the largest min_clearance_m (0.30 m).
version: "1.0.0"
description: "ImpedanceDiffusion Table I (cylinder, chair, trolley, gate, human)"

classes:
  - name: cylinder
    soft: false
    drone_drone: {mass_kg: 1, stiffness_n_per_m: 7, damping_ns_per_m: 3}
    drone_obstacle: {mass_kg: 1, stiffness_n_per_m: 9, damping_ns_per_m: 5}
    separation_distance_m: 0.5
    obstacle_deflection_m: 0.65
    global_path_tolerance_m: 0.3
    max_speed_near_m_s: 1.2
    speed_limit_radius_m: 0.65
    descriptions:
      - "a cylinder"
      - "cylinders"
      - "a cylindrical obstacle"
      - "a rigid metal pole"
      - "a tall pole"
      - "a vertical post"
      - "a pillar"
      - "a column"
      - "a round column standing upright"
      - "a vertical pipe"
      - "a tube"
      - "a round pillar"
      - "a disc"
      - "a circle"
      - "a round obstacle"
      - "a coloured cylinder"
      - "a rod"
      - "a stick"
      - "a bollard"
      - "two poles"
      - "coloured posts standing upright"

  - name: chair
    soft: false
    drone_drone: {mass_kg: 1, stiffness_n_per_m: 7, damping_ns_per_m: 3}
    drone_obstacle: {mass_kg: 0.8, stiffness_n_per_m: 10, damping_ns_per_m: 5.5}
    separation_distance_m: 0.5
    obstacle_deflection_m: 0.8
    global_path_tolerance_m: 0.4
    max_speed_near_m_s: 1.2
    speed_limit_radius_m: 0.8
    descriptions:
      - "a chair"
      - "chairs"
      - "an office chair"
      - "a swivel office chair"
      - "a plastic chair"
      - "a wooden chair"
      - "a folding chair"
      - "an armchair"
      - "a stool"
      - "a seat"
      - "a chair with a backrest"
      - "a chair seen from above"
      - "a desk chair"
      - "a piece of furniture to sit on"

  - name: trolley
    soft: false
    drone_drone: {mass_kg: 0.8, stiffness_n_per_m: 7, damping_ns_per_m: 3}
    drone_obstacle: {mass_kg: 0.8, stiffness_n_per_m: 5, damping_ns_per_m: 3}
    separation_distance_m: 0.55
    obstacle_deflection_m: 1.2
    global_path_tolerance_m: 0.5
    max_speed_near_m_s: 1.2
    speed_limit_radius_m: 1.2
    descriptions:
      - "a trolley"
      - "trolleys"
      - "a shopping cart"
      - "a shopping trolley"
      - "a supermarket cart"
      - "a cart"
      - "a cart with a wire basket"
      - "a hand truck"
      - "a luggage trolley"
      - "a service cart"
      - "a push cart"
      - "a utility cart"
      - "a wagon"

  - name: gate
    soft: false
    drone_drone: {mass_kg: 1, stiffness_n_per_m: 7, damping_ns_per_m: 3}
    drone_obstacle: {mass_kg: 1.2, stiffness_n_per_m: 8, damping_ns_per_m: 5}
    separation_distance_m: 0.4
    obstacle_deflection_m: 0.45
    global_path_tolerance_m: 0.5
    max_speed_near_m_s: 1.2
    speed_limit_radius_m: 0.45
    descriptions:
      - "a gate"
      - "gates"
      - "a square gate"
      - "a racing gate"
      - "an arch"
      - "an archway"
      - "a door frame"
      - "a doorway"
      - "a hoop"
      - "a ring"
      - "a rectangular frame"
      - "a frame"
      - "a crossbar on two uprights"
      - "an opening to fly through"
      - "a portal"

  - name: human
    soft: true
    drone_drone: {mass_kg: 5, stiffness_n_per_m: 1, damping_ns_per_m: 2}
    drone_obstacle: {mass_kg: 1, stiffness_n_per_m: 16, damping_ns_per_m: 4}
    separation_distance_m: 0.55
    obstacle_deflection_m: 1
    global_path_tolerance_m: 0.5
    max_speed_near_m_s: 0.6
    speed_limit_radius_m: 1
    min_clearance_m: 0.30
    descriptions:
      - "a person"
      - "a person standing"
      - "a person walking"
      - "people"
      - "a human"
      - "humans"
      - "a man"
      - "a woman"
      - "a child"
      - "a pedestrian"
      - "someone"
      - "a walking human"
      - "a human figure"
      - "a person wearing clothes"
      - "a crowd of people"
      - "the head of a person"

scenarios:
  - name: cylinders_and_gate
    classes: [cylinder, gate]
    descriptions: ["cylinders and a gate", "poles around a gate"]
  - name: cylinders_and_human
    classes: [cylinder, human]
    descriptions: ["cylinders and a person", "poles and people"]
  - name: chairs_and_human
    classes: [chair, human]
    descriptions: ["chairs and a person", "a person among chairs"]
  - name: trolley_and_human
    classes: [trolley, human]
    descriptions: ["a trolley and a person", "a person pushing a cart"]
  - name: mixed_hard
    classes: [cylinder, chair, trolley, gate]
    descriptions: ["cylinders, chairs, a trolley and a gate"]
  - name: mixed_all
    classes: [cylinder, chair, trolley, gate, human]
    descriptions: ["cylinders, chairs, a trolley, a gate and people"]

ignore:
  - "the white background"
  - "the background is empty"
  - "the floor"
  - "a drone"
  - "the quadcopters"
  - "the wall"
  - "the walls of the arena"
  - "the safety net"
  - "the rest of the image is empty"
  - "nothing else"
  - "the edge of the image"
  - "a shadow"
