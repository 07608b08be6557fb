# @package _global_
# The two-link arm (conf/system/two_link_arm.yaml) reaching from q = (-0.2, 1.6) to
# (0.3, 1.2) under computed torque with a 5% model error, its end effector (the declared
# body, p = (l1 cos q1 + l2 cos(q1 + q2), l1 sin q1 + l2 sin(q1 + q2))) kept clear of a disc
# in the workspace that the stabiliser alone sweeps through. The MPC keeps the nominal end
# effector clear of the disc inflated by κ r_t, κ the body's certified gain in the tube's
# metric on the system's box (pipeline/certify/body.py), linearises the end effector about
# each plan, and applies a plan only when its exact rollout keeps it clear
# (pipeline/mpc/body.py). The terminal set is the handover set, checked at the end effector.
defaults:
  - override /system: two_link_arm
  - override /bound: liu_certified
scenario:
  name: two_link_arm_reach
  start: [-0.2, 1.6, 0.0, 0.0]
  goal: [0.3, 1.2, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [0.59, 0.5], radius: 0.04}
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 1.0}
mpc:
  horizon: 20
  cost:
    kind: quadratic
    q: [1.0, 1.0, 0.1, 0.1]
    r: [0.01, 0.01]
    q_terminal: [50.0, 50.0, 1.0, 1.0]
  max_iter: 10
  tol: 1.0e-4
  trust_radius: 1.0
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
