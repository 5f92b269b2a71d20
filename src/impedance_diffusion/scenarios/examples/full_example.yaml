# Every optional field of the scenario format in one file (see docs/scenario-format.md).
name: full_example
description: All seven classes (one unknown), a looping and a one-way walker, a custom formation.
arena:
  width_m: 5.0
  height_m: 4.0
  altitude_m: 1.2
start_m: [0.5, 2.0]
goal_m: [4.5, 2.0]
swarm:
  num_followers: 3
  formation_angles_deg: [90.0, 180.0, 270.0]
  spawn_radius_m: 0.4
obstacles:
- name: pole
  kind: cylinder
  x_m: 1.2
  y_m: 3.2
  radius_m: 0.12
  height_m: 2.0
- name: chair_1
  kind: chair
  x_m: 1.5
  y_m: 0.8
  yaw_rad: 0.3
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
- name: trolley_1
  kind: trolley
  x_m: 3.5
  y_m: 3.2
  yaw_rad: 0.785
  length_m: 0.8
  width_m: 0.5
  height_m: 1.0
  color_rgb: [200, 120, 40]
- name: gate_1
  kind: gate
  x_m: 2.5
  y_m: 2.0
  yaw_rad: 0.0
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: walker_loop
  kind: human
  x_m: 3.5
  y_m: 1.0
  radius_m: 0.25
  height_m: 1.75
  motion:
    waypoints_m: [[4.2, 1.0], [4.2, 0.5]]
    speed_m_s: 0.4
    loop: true
- name: walker_once
  kind: human
  x_m: 2.0
  y_m: 3.4
  radius_m: 0.25
  height_m: 1.8
  motion:
    waypoints_m: [[2.0, 2.9]]
    speed_m_s: 0.3
    loop: false
- name: back_wall
  kind: wall
  x_m: 4.0
  y_m: 3.9
  yaw_rad: 0.0
  length_m: 1.6
  width_m: 0.1
  height_m: 2.5
- name: crate
  kind: unknown
  x_m: 0.6
  y_m: 0.5
  yaw_rad: 0.2
  length_m: 0.4
  width_m: 0.3
  height_m: 0.8
