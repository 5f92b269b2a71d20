name: E2_A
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
- name: pole_1
  kind: cylinder
  x_m: 1.2
  y_m: 1.6
  radius_m: 0.1
  height_m: 2.0
- name: gate
  kind: gate
  x_m: 1.85
  y_m: 1.8
  opening_m: 0.8
  post_radius_m: 0.05
  height_m: 1.6
- name: pole_2
  kind: cylinder
  x_m: 2.45
  y_m: 1.95
  radius_m: 0.1
  height_m: 2.0
description: 'E2: two cylinders and a gate'
