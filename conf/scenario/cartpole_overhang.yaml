# @package _global_
# The cart-pole (conf/system/cartpole.yaml) carried 1 m to rest with its pole upright, and
# its pole's tip passing under an overhang: the declared body is the tip,
# p = (x + 2 l sin θ, 2 l cos θ), so the obstacle lives in the plane of the tip, not of two
# states. The MPC keeps the nominal tip clear of the overhang inflated by κ r_t, κ the
# body's certified gain in the tube's metric on the system's box (pipeline/certify/body.py),
# and linearises the tip about each plan; a plan is applied only when its exact rollout
# keeps the tip clear (pipeline/mpc/body.py). The rest is the certified cart-pole's set-up
# (conf/scenario/cartpole_certified.yaml): the handover terminal set, checked at the tip,
# whose hover point may move 1 per subproblem here, and the full SCP at every step
# (mpc.scheme=scp): with one RTI subproblem per step, the continuation under the overhang,
# linearised about the shifted plan, failed its exact check at 21-79 of 80 noise-free steps
# (measured over back-off and retry variants; each fell back on the shifted verified plan).
defaults:
  - override /system: cartpole
  - override /bound: liu_certified
system:
  T: 80
  body: [x + 2 * half_length * sin(theta), 2 * half_length * cos(theta)]
  noise_variance:
    literal: 1.0e-8
    eta_squared: 1.0e-8
scenario:
  name: cartpole_overhang
  start: [-1.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    # the underside is 4 cm above the upright tip (height 2 l = 1): room for the tube
    - {kind: polygon, vertices: [[-0.7, 1.04], [-0.3, 1.04], [-0.3, 1.5], [-0.7, 1.5]]}
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 1.0}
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
