name: E7_B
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
- name: chair
  kind: chair
  x_m: 1.7
  y_m: 1.55
  yaw_rad: -0.3
  length_m: 0.45
  width_m: 0.45
  height_m: 0.9
- name: person
  kind: human
  x_m: 2.35
  y_m: 0.6
  radius_m: 0.25
  height_m: 1.75
  motion:
    waypoints_m:
    - - 2.35
      - 2.9
    speed_m_s: 0.4
    loop: true
description: 'E7: a human walking across near the goal and a chair'
