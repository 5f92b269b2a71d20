name: E5_C
arena:
  width_m: 3.5
  height_m: 3.5
  altitude_m: 1.0
start_m:
- 0.8
- 1.75
goal_m:
- 2.7
- 1.75
swarm:
  num_followers: 2
obstacles:
- name: pole_1
  kind: cylinder
  x_m: 1.1
  y_m: 1.6
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.45
  y_m: 1.95
  radius_m: 0.1
  height_m: 2.0
- name: pole_3
  kind: cylinder
  x_m: 1.8
  y_m: 1.6
  radius_m: 0.1
  height_m: 2.0
- name: pole_4
  kind: cylinder
  x_m: 2.15
  y_m: 1.95
  radius_m: 0.1
  height_m: 2.0
- name: pole_5
  kind: cylinder
  x_m: 2.5
  y_m: 1.75
  radius_m: 0.08
  height_m: 2.0
description: 'E5: five cylinders in a slalom'
