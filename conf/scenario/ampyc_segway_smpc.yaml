# @package _global_
# ampyc's SMPC example on its segway (conf/system/ampyc_segway.yaml), as our set-erosion MPC
# poses it: ampyc's x0 = (20°, 30°), its state constraints as a declared state box
# (|angle| <= 30°, |rate| <= 45°; the input box |v| <= 5 is on the input beside the tube
# feedback), its horizon N = 10 and weights Q = I, R = 10, and a Lyapunov ellipsoid at the
# goal as terminal set (a ball is not invariant: ‖A + BK‖₂ = 1.387). `make peers` runs it
# beside ampyc's own RI and IF SMPCs (pipeline/report/peers.py).
defaults:
  - override /system: ampyc_segway
  - override /bound: shaped
system:
  state_box: {low: [-0.5235987755982988, -0.7853981633974483],
              high: [0.5235987755982988, 0.7853981633974483]}
scenario:
  name: ampyc_segway_smpc
  start: [0.3490658503988659, 0.5235987755982988]
  goal: [0.0, 0.0]
  d_min: 1.0
  layout: null
  obstacles: []
  terminal: {kind: ellipsoid, radius: 0.1}
mpc:
  horizon: 10
  cost: {kind: quadratic, q: [1.0, 1.0], r: [10.0], q_terminal: [1.0, 1.0]}
sim:
  noise: true
  controller: mpc
  n_trajectories: 200
  workers: 2
  shards: 1
  shard: 0
  record_trajectories: 20
  record_setup_errors: false
