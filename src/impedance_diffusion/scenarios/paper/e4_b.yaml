name: E4_B
arena:
  width_m: 3.5
  height_m: 3.5
  altitude_m: 1.0
start_m:
- 0.9
- 1.75
goal_m:
- 2.55
- 1.75
swarm:
  num_followers: 2
obstacles:
- name: trolley
  kind: trolley
  x_m: 1.45
  y_m: 1.9
  yaw_rad: 0.2
  length_m: 0.8
  width_m: 0.5
  height_m: 1.0
- name: chair
  kind: chair
  x_m: 2.05
  y_m: 1.6
  yaw_rad: -0.5
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
description: 'E4: trolley then chair'
