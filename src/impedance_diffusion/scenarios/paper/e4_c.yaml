name: E4_C
arena:
  width_m: 3.5
  height_m: 3.5
  altitude_m: 1.0
start_m:
- 0.95
- 1.1
goal_m:
- 2.45
- 2.65
swarm:
  num_followers: 2
obstacles:
- name: chair
  kind: chair
  x_m: 1.35
  y_m: 1.35
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
- name: trolley
  kind: trolley
  x_m: 2.0
  y_m: 1.9
  yaw_rad: 0.8
  length_m: 0.8
  width_m: 0.5
  height_m: 1.0
description: 'E4: chair and trolley, diagonal route'
