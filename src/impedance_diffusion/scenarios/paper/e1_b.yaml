name: E1_B
arena:
  width_m: 3.5
  height_m: 3.5
  altitude_m: 1.0
start_m:
- 0.7
- 1.5
goal_m:
- 2.85
- 2.1
swarm:
  num_followers: 2
obstacles:
- name: gate
  kind: gate
  x_m: 1.5
  y_m: 2.05
  yaw_rad: 0.25
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: pole
  kind: cylinder
  x_m: 2.25
  y_m: 1.55
  radius_m: 0.12
  height_m: 2.0
description: 'E1: cylinder and gate, offset gate'
