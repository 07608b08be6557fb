# @package _global_
# ampyc's segway (conf/system/ampyc_segway.yaml) with its state constraints as a declared
# state box, |angle| <= 30°, |rate| <= 45°, and no obstacles: safety is the box alone. From
# an angle of 28°, the stabiliser's noisy closed loop (sim.controller=stabiliser) leaves the
# box in some trajectories; the safety rate counts them (path_safety_rate).
defaults:
  - override /system: ampyc_segway
system:
  state_box: {low: [-0.5235987755982988, -0.7853981633974483],
              high: [0.5235987755982988, 0.7853981633974483]}
scenario:
  name: ampyc_segway_box
  start: [0.4886921905584123, 0.0]
  goal: [0.0, 0.0]
  d_min: 1.0
  layout: null
  obstacles: []
  terminal: {kind: ball, radius: 0.3}
mpc:
  horizon: 20
  cost: {kind: quadratic, q: [1.0, 1.0], r: [0.1], q_terminal: [1.0, 1.0]}
sim:
  noise: true
  # the stabiliser alone (u = 0); sim.controller=mpc for the set-erosion MPC
  controller: stabiliser
  n_trajectories: 1
  workers: 1
  shards: 1
  shard: 0
  record_trajectories: 20
  record_setup_errors: false
