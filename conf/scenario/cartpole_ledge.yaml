# @package _global_
# The cart-pole (conf/system/cartpole.yaml) carried 1 m to rest with its pole upright, its
# pole's tip clearing a ledge just after the start: the declared body is the tip,
# p = (x + 2 l sin θ, 2 l cos θ), so the obstacle lives in the plane of the tip, not of two
# states. The ledge's top is 4 mm below the upright tip over x_tip in [-0.95, -0.85], where
# the fastest plan accelerates and tilts the pole (its tip dips to 0.9934 with no ledge): the
# MPC must carry the cart more gently while the tip is over it. The stabiliser alone, slower,
# clears it. The MPC keeps the nominal tip clear of the ledge inflated by κ r_t, κ the
# body's certified gain in the tube's metric on the system's box (pipeline/certify/body.py),
# and linearises the tip about each plan; a plan is applied only when its exact rollout
# keeps the tip clear (pipeline/mpc/body.py). Why not under an overhang: the upright tip is
# the highest the tip can be, so an overhang above it never binds, and one below it asks
# for a limbo that the convex restriction does not find (its tangent row at the
# overhang's corner keeps the tip in front of it; measured: the cart stopped before it).
# The noise is 1e-10 per step (σ = 1e-5): the tip's height moves as 1 - cos θ, second order
# in the tilt, so a ledge that binds sits millimetres from the tip; at 1e-8 the tube's
# κ r_t (0.02 over the ledge) left no room between the fastest plan's dip and the top.
# The rest is the certified cart-pole's set-up (conf/scenario/cartpole_certified.yaml):
# the handover terminal set, checked at the tip, whose hover point may move 1 per
# subproblem here, and the full SCP at every step (mpc.scheme=scp).
defaults:
  - override /system: cartpole
  - override /bound: liu_certified
system:
  T: 80
  body: [x + 2 * half_length * sin(theta), 2 * half_length * cos(theta)]
  noise_variance:
    literal: 1.0e-10
    eta_squared: 1.0e-10
scenario:
  name: cartpole_ledge
  start: [-1.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    # the top is 4 mm below the upright tip (height 2 l = 1)
    - {kind: polygon, vertices: [[-0.95, 0.5], [-0.85, 0.5], [-0.85, 0.996], [-0.95, 0.996]]}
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
