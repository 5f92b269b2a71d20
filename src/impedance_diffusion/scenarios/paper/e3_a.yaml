name: E3_A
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
- name: pole
  kind: cylinder
  x_m: 1.2
  y_m: 1.8
  radius_m: 0.1
  height_m: 2.0
- name: gate
  kind: gate
  x_m: 1.8
  y_m: 1.75
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: chair
  kind: chair
  x_m: 2.4
  y_m: 1.6
  yaw_rad: 0.4
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
description: 'E3: cylinder, gate and chair'
