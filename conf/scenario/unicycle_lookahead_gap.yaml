# @package _global_
# The paper's unicycle gap (Fig. 1) for the look-ahead unicycle: the body starts at
# (2.2, 3.6) heading π/3 (q0 = p0 + ℓ(cos θ0, sin θ0)); the look-ahead point goes to the
# origin through one gap of width d_min. The stabiliser alone (ũ = 0) runs q straight at the
# goal, and the wall is placed so that the body then passes 0.04 from a circle: safe, but
# inside the eroded margin ℓ + r_q (Fig. 1(c)). Obstacles are inflated by ℓ + r_q around
# the nominal q (‖p - q‖ = ℓ).
defaults:
  - override /system: unicycle_lookahead
scenario:
  name: unicycle_lookahead_gap
  start: [2.3, 3.7732050807568877, 1.0471975511965976]
  goal: [0.0, 0.0, 0.0]
  d_min: 1.04
  # the wall across start→goal at 0.35 of the way, its gap 0.47 to the side of the straight
  # line: the body under ũ = 0 crosses the wall 0.01 on the other side, 0.04 from a circle
  layout: {kind: gap, radius: 0.5, per_side: 2, position: 0.35, gap_offset: 0.47}
  obstacles: null
  # X_f: a ball around the goal in q, invariant under ũ = 0 (q+ = (1 - ηk) q), where ũ = 0
  # keeps the step solvable (checked at set-up)
  terminal: {kind: ball, radius: 0.3}
mpc:
  # the whole task in one plan at t = 0 (the look-ahead point moves at most ℓ sin(max_turn)/η
  # = 1.86 per second: 20 steps cannot reach X_f from the start through the gap)
  horizon: 30
  # the paper's L1 cost on the look-ahead point: a‖q‖₁ + b‖ũ‖₁, terminal a‖q‖ (the heading
  # at the goal is not controllable by any smooth law, Brockett; it carries no cost)
  cost: {kind: l1, a: 1.0, b: 0.1, state_weights: [1.0, 1.0, 0.0]}
  max_iter: 10
  tol: 1.0e-3
  trust_radius: 1.0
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
  # direct: our Clarabel layout (fast); cvxpy: the CVXPY DPP reference (any solver)
  backend: direct
  solver: CLARABEL
  # Clarabel settings (both backends). Without iterative refinement each interior-point
  # iteration costs about half here; the direct backend repeats a solve that does not reach
  # "Solved" with refinement on, so this trades time, not answers. Without equilibration
  # (these programs are scaled to order one already: every solve of 60 trajectories reached
  # "Solved" in as many iterations) a solver keeps nothing of the data it was built with, so
  # it is kept across trajectories instead of rebuilt for each (pipeline/mpc/conic.py).
  solver_options: {iterative_refinement_enable: false, equilibrate_enable: false}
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
