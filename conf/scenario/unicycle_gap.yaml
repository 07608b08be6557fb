# @package _global_
# The paper's unicycle example (Fig. 1): from (2.2, 3.6, π/3) to the origin through one gap of
# width d_min in a wall of circles. Placed so that the stabiliser alone (u = 0) runs the
# nominal within 0.04 of a circle: safe, but inside the eroded margin (Fig. 1(c)).
defaults:
  - override /system: unicycle
scenario:
  name: unicycle_gap
  start: [2.2, 3.6, 1.0471975511965976]
  goal: [0.0, 0.0, 0.0]
  d_min: 1.04
  # circles of this radius, per_side on each side of the gap, on the line across
  # start→goal at `position` (fraction from the start), gap shifted by gap_offset along it
  layout: {kind: gap, radius: 0.5, per_side: 2, position: 0.35, gap_offset: 0.2}
  # an explicit list replaces the layout, e.g. [{kind: circle, center: [1, 2], radius: 0.5}]
  obstacles: null
  # X_f: a ball around the goal position, invariant under u = 0 (Assumption 3.1)
  terminal: {kind: ball, radius: 0.3}
mpc:
  horizon: 20
  # the paper's L1 cost: a‖x‖₁ + b‖u‖₁, terminal a‖x‖
  cost: {kind: l1, a: 1.0, b: 0.1}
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
  # mpc.backend=acados: the damping of its SQP-RTI step (Levenberg-Marquardt)
  acados_damping: 0.1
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
