name: E6_C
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
  y_m: 1.75
  radius_m: 0.1
  height_m: 2.0
- name: pole_2
  kind: cylinder
  x_m: 1.7
  y_m: 2.25
  radius_m: 0.1
  height_m: 2.0
- name: person
  kind: human
  x_m: 1.9
  y_m: 1.3
  radius_m: 0.25
  height_m: 1.75
- name: pole_3
  kind: cylinder
  x_m: 2.3
  y_m: 1.95
  radius_m: 0.1
  height_m: 2.0
- name: pole_4
  kind: cylinder
  x_m: 2.6
  y_m: 1.45
  radius_m: 0.1
  height_m: 2.0
description: 'E6: four cylinders and a human beside the route'
