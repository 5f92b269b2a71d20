# `impdiff demo` (and `make demo`): `impdiff run` on the paper's E6 as the authors' ceiling camera sees it.
# The image is render_topview(E6, PinholeCeilingCamera(4.4 m, 78 deg diagonal, 1920x1080, centre (1.75, 1.75)));
# E6 is the simulator's ground truth (the physics); the swarm's controller and planner get the image.
image: e6_ceiling_1920x1080.png
camera: pinhole:4.4,78
arena_m: [3.5, 3.5]
start_m: [0.8, 1.75]
goal_m: [2.7, 1.75]
ground_truth: e6_a.yaml   # scenarios/paper/
