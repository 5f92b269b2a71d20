name: E8_A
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
- name: person_1
  kind: human
  x_m: 1.4
  y_m: 2.9
  radius_m: 0.25
  height_m: 1.75
  motion:
    waypoints_m:
    - - 1.4
      - 0.6
    speed_m_s: 0.35
    loop: true
- name: person_2
  kind: human
  x_m: 2.3
  y_m: 0.6
  radius_m: 0.25
  height_m: 1.75
  motion:
    waypoints_m:
    - - 2.3
      - 2.9
    speed_m_s: 0.35
    loop: true
description: 'E8: two humans walking across'
