# @package _global_
# The quadrotor scenario of quadrotor_obstacle.yaml with a guarantee that holds where its
# trajectories go: bound=liu_certified certifies the metric's L_M on a box
# (conf/bound/liu_certified.yaml), and the MPC keeps the nominal in that box shrunk
# by the tube's shadow, so the actual state stays in it. The terminal set is the handover set
# (pipeline/mpc/handover.py): the plan must end where the LQR about a hover point h (chosen by
# the MPC) keeps the nominal in the eroded safe set and the shrunk box until T. The hover
# ellipsoid would have to fit the shrunk box and held the plan so near hover that the
# quadrotor crawled. The task's cost-to-go lets the 20-step plan see the rest of the task.
defaults:
  - override /system: quadrotor
  - override /bound: liu_certified
# the box (p_x, p_z, θ, v_x, v_z, θ̇); null: unbounded (the quadrotor's Jacobian does not
# depend on the position). Body-frame velocities, asymmetric: the task flies toward +x and
# -z (from (-1.5, 1) to the origin), and the contraction is hardest at the largest speeds,
# so the box gives speed only where the task needs it
# a declared quadrotor (system=quadrotor_declared) is certified by pipeline/certify: its
# L_M - 1 is about 1e-4, so the branch and bound goes to 1e-6
bound:
  tol: 1.0e-6
  box:
    low: [null, null, -0.3, -0.5, -2.0, -2.0]
    high: [null, null, 0.3, 2.0, 0.5, 2.0]
scenario:
  name: quadrotor_certified
  start: [-1.5, 1.0, 0.0, 0.0, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  d_min: null
  layout: null
  obstacles:
    - {kind: circle, center: [-1.25, 0.3], radius: 0.15}
  # X_f,s(h): the LQR about ĥ from the plan's end stays safe and in the box until T (checked
  # exactly on the continuation; `samples` times of it linearised in the subproblem).
  # task_cost: c times the quadratic cost (q, and q_terminal at T) of that continuation until
  # T joins the objective, so the hover point may lie beyond the goal and the task ends there
  # by T; `trust`: ‖h - h̄‖∞ per subproblem (m); `weight` on ‖h - goal‖² (0: none)
  terminal: {kind: handover, samples: 64, weight: 0.0, task_cost: 1.0, trust: 0.25}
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
  # layout; cvxpy: the CVXPY DPP reference (any solver)
  backend: daqp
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
