# `impdiff demo` (and `make demo`): `impdiff run` on the paper's E6 as a photoreal ceiling camera sees it.
# The images are scripts/make_demo_images.py --seed 3: render_ceiling_shots(E6, the pinhole 4.4 m, 78 deg
# diagonal, 1920x1080 camera over (1.75, 1.75)): the scene, and the same camera's empty arena (the background).
# E6 is the simulator's ground truth (the physics); the swarm's controller and planner get the images.
image: e6_photoreal_1920x1080.jpg
background: e6_photoreal_empty_1920x1080.jpg
camera: pinhole:4.4,78
arena_m: [3.5, 3.5]
start_m: [0.8, 1.75]
goal_m: [2.7, 1.75]
ground_truth: e6_a.yaml   # scenarios/paper/
