name: E6_A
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
  x_m: 1.15
  y_m: 1.5
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.3
  y_m: 2.15
  radius_m: 0.1
  height_m: 2.0
- name: person
  kind: human
  x_m: 1.85
  y_m: 1.75
  radius_m: 0.25
  height_m: 1.75
- name: pole_3
  kind: cylinder
  x_m: 2.4
  y_m: 1.35
  radius_m: 0.1
  height_m: 2.0
- name: pole_4
  kind: cylinder
  x_m: 2.45
  y_m: 2.2
  radius_m: 0.1
  height_m: 2.0
description: 'E6: four cylinders and a standing human'
