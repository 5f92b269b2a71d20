name: E6_B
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
  y_m: 1.9
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.5
  y_m: 1.4
  radius_m: 0.1
  height_m: 2.0
- name: person
  kind: human
  x_m: 2.0
  y_m: 2.1
  radius_m: 0.25
  height_m: 1.75
- name: pole_3
  kind: cylinder
  x_m: 2.2
  y_m: 1.35
  radius_m: 0.1
  height_m: 2.0
- name: pole_4
  kind: cylinder
  x_m: 2.55
  y_m: 2.1
  radius_m: 0.1
  height_m: 2.0
description: 'E6: four cylinders and a human, cluttered'
