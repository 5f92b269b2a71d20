name: E1_A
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
- name: gate
  kind: gate
  x_m: 1.35
  y_m: 1.75
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: pole
  kind: cylinder
  x_m: 2.15
  y_m: 1.65
  radius_m: 0.1
  height_m: 2.0
description: 'E1: cylinder and gate, gate on the line'
