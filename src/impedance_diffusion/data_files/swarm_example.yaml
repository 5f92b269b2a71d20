# Three Crazyflie 2.1 for the paper's scenarios (3.5 m x 3.5 m arena, start at (0.7, 1.75)).
# Fields: docs/hardware.md. Drones stand on the floor at initial_position_m (arena frame) before take-off,
# where the formation starts: leader at the start, followers on their circle (left, then right of the path).
drones:
  - {name: cf1, uri: radio://0/80/2M/E7E7E7E701, initial_position_m: [0.70, 1.75]}
  - {name: cf2, uri: radio://0/80/2M/E7E7E7E702, initial_position_m: [0.45, 2.18]}
  - {name: cf3, uri: radio://0/80/2M/E7E7E7E703, initial_position_m: [0.45, 1.32]}
leader: cf1
flight_altitude_m: 1.0          # = the scenario's arena.altitude_m
pose_source: onboard            # onboard: stateEstimate log blocks; mocap: the mocap section below
# mocap: {system: vicon, hostname: 192.168.1.10}
frame:                          # arena -> world (the estimators' frame): p_world = Rz(yaw) p_arena + t
  translation_m: [-1.75, -1.75, 0.0]   # the arena's centre at the world origin
  yaw_rad: 0.0
yaw_rad: 0.0
takeoff_duration_s: 2.5
land_duration_s: 3.0
move_speed_m_s: 0.3
pose_log_period_ms: 20
preflight:
  min_battery_v: 3.8
  estimator_variance_threshold: 0.001
  estimator_window: 10
  estimator_period_ms: 100
  estimator_timeout_s: 15.0
  position_tolerance_m: 0.3
  connect_timeout_s: 20.0
toc_cache_dir: ""
