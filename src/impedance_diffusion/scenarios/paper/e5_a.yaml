name: E5_A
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
  x_m: 1.1
  y_m: 1.75
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.5
  y_m: 2.3
  radius_m: 0.1
  height_m: 2.0
- name: pole_3
  kind: cylinder
  x_m: 1.7
  y_m: 1.3
  radius_m: 0.1
  height_m: 2.0
- name: pole_4
  kind: cylinder
  x_m: 2.1
  y_m: 1.9
  radius_m: 0.1
  height_m: 2.0
- name: pole_5
  kind: cylinder
  x_m: 2.5
  y_m: 1.5
  radius_m: 0.1
  height_m: 2.0
description: 'E5: five cylinders, sparse'
