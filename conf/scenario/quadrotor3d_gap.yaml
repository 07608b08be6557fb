# @package _global_
# The 12-state quadrotor (conf/system/quadrotor3d.yaml) flying from 0.65 m away through a
# gap between two posts in the horizontal plane (p_x, p_y) to hover at the origin; the
# stabiliser alone clips the upper post's inflation. Its metric is certified on the
# system's box with the second-order bound (pipeline/certify/contraction.py), the MPC keeps
# the nominal in that box shrunk by the tube, and the terminal set is the handover set (the
# certified quadrotor's). Why so near: the handover's hover input K (h - goal) must lie in
# the torque box (±0.01 N m), and the LQR's torque gain on the position is 0.086 per metre,
# so its hover points lie within about 0.1 m of the goal (trust 0.1). The full SCP at every
# step (mpc.scheme=scp): the RTI subproblem, its posts inflated by rti_backoff = 0.03 more,
# was infeasible about the shifted plan at 99 of 100 noise-free steps in this narrow gap.
defaults:
  - override /system: quadrotor3d
  - override /bound: liu_certified
system:
  T: 100
bound:
  second_order: true
  budget: 3000
  refits: 2
  metric:
    conditions: [100]
    tol: 1.0e-3
scenario:
  name: quadrotor3d_gap
  start: [-0.6, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [-0.3, 0.25], radius: 0.1}
    - {kind: circle, center: [-0.3, -0.25], radius: 0.1}
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 0.1}
mpc:
  horizon: 20
  cost:
    kind: quadratic
    q: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    r: [0.01, 0.01, 0.01, 0.01]
    q_terminal: [50.0, 50.0, 50.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  max_iter: 10
  tol: 1.0e-4
  trust_radius: 3.0
  trust_shrink: 0.5
  scheme: scp
  rti_backoff: 0.03
  rti_retries: 2
  rti_retry_shrink: 0.5
  reuse_first_step: true
  backend: daqp
  solver: CLARABEL
  solver_options: {}
sim:
  noise: true
  controller: mpc
  n_trajectories: 1
  workers: 1
  shards: 1
  shard: 0
  record_trajectories: 20
  record_setup_errors: false
