name: E3_B
arena:
  width_m: 3.5
  height_m: 3.5
  altitude_m: 1.0
start_m:
- 0.7
- 1.75
goal_m:
- 2.8
- 1.75
swarm:
  num_followers: 2
obstacles:
- name: chair
  kind: chair
  x_m: 1.25
  y_m: 1.95
  yaw_rad: 0.2
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
- name: gate
  kind: gate
  x_m: 1.9
  y_m: 1.65
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: pole
  kind: cylinder
  x_m: 2.45
  y_m: 1.9
  radius_m: 0.12
  height_m: 2.0
description: 'E3: chair, gate and cylinder, cluttered'
