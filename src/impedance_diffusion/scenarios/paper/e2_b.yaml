name: E2_B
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
  x_m: 1.3
  y_m: 2.0
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.5
  y_m: 1.45
  radius_m: 0.1
  height_m: 2.0
- name: gate
  kind: gate
  x_m: 2.3
  y_m: 1.75
  opening_m: 0.9
  post_radius_m: 0.05
  height_m: 1.6
description: 'E2: two cylinders flanking the route, then a gate'
