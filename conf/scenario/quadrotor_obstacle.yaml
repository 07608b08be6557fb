# @package _global_
# The planar quadrotor in the spirit of the paper's Fig. 2: from a hover at (-1.5, 1) to the
# origin; the LQR stabiliser alone flies the nominal through the circle.
defaults:
  - override /system: quadrotor
scenario:
  name: quadrotor_obstacle
  start: [-1.5, 1.0, 0.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [-1.25, 0.3], radius: 0.15}
  # X_f: LQR ellipsoids {(x - ĥ)ᵀP(x - ĥ) <= level} around safe hover states ĥ; the
  # terminal input u = K(ĥ - goal) holds the hover (pipeline/terminal.py)
  terminal: {kind: hover, level: 400.0}
mpc:
  horizon: 20
  cost:
    kind: quadratic
    q: [1.0, 1.0, 0.1, 0.1, 0.1, 0.1]
    r: [0.01, 0.01]
    q_terminal: [50.0, 50.0, 1.0, 1.0, 1.0, 1.0]
  max_iter: 10
  tol: 1.0e-4
  trust_radius: 3.0
  trust_shrink: 0.5
  # rti: one verified subproblem per step about the shifted plan (real-time iteration);
  # scp: SCP to convergence every step (the reference). Both apply only verified plans.
  scheme: rti
  # rti: obstacles inflated and X_f shrunk by this inside the subproblem only (plans are
  # verified on the true sets), and retries at a trust region shrunk by rti_retry_shrink
  rti_backoff: 0.03
  rti_retries: 2
  rti_retry_shrink: 0.5
  # the t = 0 step (X_0 = x_0 in every trajectory) computed once per worker
  reuse_first_step: true
  # daqp: the condensed dense QP (the quadratic cost makes it one; the terminal ellipsoid
  # exactly, through its multiplier; phase 1 on Clarabel); direct: our sparse Clarabel
  # layout; cvxpy: the CVXPY DPP reference (any solver); acados: its SQP-RTI on the
  # nonconvex problem, plans applied only when verified (pipeline/mpc/acados.py)
  backend: daqp
  # acados: the damping of its step (Levenberg-Marquardt); at 0.1, 47 of 300 steps fell
  # back here (the hover point moved too far in one step), at 1.0 none
  acados_damping: 1.0
  solver: CLARABEL
  solver_options: {}
sim:
  noise: true
  # mpc: the set-erosion MPC; stabiliser: u = 0 (the comparison of Fig. 1(c))
  controller: mpc
  # closed-loop trajectories (Monte Carlo when > 1), each seeded from `seed`
  n_trajectories: 1
  workers: 1
  # split the Monte Carlo into `shards` jobs of a multirun (sim.shard=range(0,K)), merged
  # into one run at its end (docs/usage.md: past one machine)
  shards: 1
  shard: 0
  # trajectories drawn in recording.rrd
  record_trajectories: 20
  # true: a tube that leaves no room for X_f (Assumption 3.1) is recorded as an infeasible
  # run instead of stopping with an error (feasibility sweeps)
  record_setup_errors: false
