# @package _global_
# The kinematic bicycle (conf/system/bicycle_platoon.yaml) overtaking a car: in the frame of
# the reference point moving along the lane at v_ref = 1 m/s, the car ahead drives at v_ref
# too, so it is a disc at rest in this frame (radius 0.12 at e_x = -0.45, in the lane). The
# bicycle starts 0.9 m behind the reference, in the lane at v_ref, and must end at the
# reference, ahead of the car: the stabiliser alone drives through the car, the MPC swerves
# to the left of it, keeping the nominal clear of the car inflated by the certified tube.
# The terminal set is the handover set: the plan must end where the LQR about a point of
# the (e_x, e_y) plane, driving at v_ref, keeps the nominal clear and in the certified box,
# shrunk by the tube, until T. The horizon is 40 steps (2 s): with 20 the first plans, which
# must start the swerve, were unverified or infeasible at 12 of the first 14 steps (each
# falling back on the shifted verified plan); with 40, none.
defaults:
  - override /system: bicycle_platoon
  - override /bound: liu_certified
scenario:
  name: bicycle_overtake
  start: [-0.9, 0.0, 0.0, 1.0]
  goal: [0.0, 0.0, 0.0, 1.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [-0.45, 0.0], radius: 0.12}
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 1.0}
mpc:
  horizon: 40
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
