# The paper's 20 experimental configurations (Table III scenario types E1-E8).
configurations:
- file: e1_a.yaml
  type: E1
  dynamic: false
  astar_length_m: 2.253
- file: e1_b.yaml
  type: E1
  dynamic: false
  astar_length_m: 2.409
- file: e2_a.yaml
  type: E2
  dynamic: false
  astar_length_m: 2.208
- file: e2_b.yaml
  type: E2
  dynamic: false
  astar_length_m: 2.118
- file: e3_a.yaml
  type: E3
  dynamic: false
  astar_length_m: 2.484
- file: e3_b.yaml
  type: E3
  dynamic: false
  astar_length_m: 2.299
- file: e4_a.yaml
  type: E4
  dynamic: false
  astar_length_m: 2.368
- file: e4_b.yaml
  type: E4
  dynamic: false
  astar_length_m: 2.482
- file: e4_c.yaml
  type: E4
  dynamic: false
  astar_length_m: 2.469
- file: e5_a.yaml
  type: E5
  dynamic: false
  astar_length_m: 2.344
- file: e5_b.yaml
  type: E5
  dynamic: false
  astar_length_m: 2.417
- file: e5_c.yaml
  type: E5
  dynamic: false
  astar_length_m: 2.401
- file: e6_a.yaml
  type: E6
  dynamic: false
  astar_length_m: 2.341
- file: e6_b.yaml
  type: E6
  dynamic: false
  astar_length_m: 2.163
- file: e6_c.yaml
  type: E6
  dynamic: false
  astar_length_m: 2.299
- file: e7_a.yaml
  type: E7
  dynamic: true
  astar_length_m: 2.299
- file: e7_b.yaml
  type: E7
  dynamic: true
  astar_length_m: 2.344
- file: e8_a.yaml
  type: E8
  dynamic: true
  astar_length_m: 2.118
- file: e8_b.yaml
  type: E8
  dynamic: true
  astar_length_m: 2.118
- file: e8_c.yaml
  type: E8
  dynamic: true
  astar_length_m: 2.118
