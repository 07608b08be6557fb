# @package _global_
# The cart-pole (conf/system/cartpole.yaml) carried 1 m to rest with its pole upright, with a
# guarantee that holds where it goes: bound=liu_certified synthesises a contraction metric
# and certifies its L_M on the system's box (pipeline/synthesis.py); the MPC keeps the
# nominal in that box shrunk by the tube's shadow. The obstacle lives in the (x, v) phase
# plane of the first two states: a speed limit, the cart must pass x = -0.5 below about
# 0.3 m/s. The terminal set is the handover set (as the certified quadrotor's): the plan must
# end where the LQR about a point h of the (x, v) plane keeps the nominal safe and in the
# shrunk box until T; its hover point may move 5 per subproblem (at the quadrotor's 0.25 the
# first subproblems, whose hover point starts at x0, are infeasible for 5 steps).
# The noise is 1e-8 per step (σ = 1e-4): at the system's 1e-6 the certified tube's shadow in
# (x, v) is 0.36, wider than the speed limit it must respect.
defaults:
  - override /system: cartpole
  - override /bound: liu_certified
system:
  T: 80
  noise_variance:
    literal: 1.0e-8
    eta_squared: 1.0e-8
scenario:
  name: cartpole_certified
  start: [-1.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [-0.5, 0.45], radius: 0.15}
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 5.0}
mpc:
  horizon: 20
  cost:
    kind: quadratic
    q: [1.0, 0.1, 0.1, 0.1]
    r: [0.01]
    q_terminal: [50.0, 1.0, 1.0, 1.0]
  max_iter: 10
  tol: 1.0e-4
  trust_radius: 3.0
  trust_shrink: 0.5
  scheme: rti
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
