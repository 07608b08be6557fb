# @package _global_
# The drag hovercraft (conf/system/drag_hovercraft.yaml) through a gap, with a guarantee that
# holds where it goes: bound=liu_certified fits contraction metrics where the contraction is
# hardest on the system's Lipschitz region and certifies each one's L_M over the whole region
# and all of U (pipeline/certify). The MPC keeps the nominal's velocities in that box shrunk
# by the tube's shadow (the Jacobian does not depend on the position, so the position is
# free), and the actual state stays where L_M holds.
defaults:
  - override /system: drag_hovercraft
  - override /bound: liu_certified
# the speeds the certified box allows (|v| <= 1.5 less the tube) need more than the system's
# 30 steps to reach the goal
system:
  T: 50
scenario:
  name: drag_hovercraft_certified
  start: [2.2, 3.6, 0.0, 0.0]
  goal: [0.0, 0.0, 0.0, 0.0]
  d_min: 1.2
  layout: {kind: gap, radius: 0.5, per_side: 2, position: 0.35, gap_offset: 0.2}
  obstacles: null
  terminal: {kind: hover, level: 1.0}
mpc:
  horizon: 30
  cost: {kind: l1, a: 1.0, b: 0.1}
  max_iter: 10
  tol: 1.0e-3
  trust_radius: 1.0
  trust_shrink: 0.5
  scheme: rti
  rti_backoff: 0.03
  rti_retries: 2
  rti_retry_shrink: 0.5
  reuse_first_step: true
  backend: direct
  solver: CLARABEL
  solver_options: {iterative_refinement_enable: false}
sim:
  noise: true
  controller: mpc
  n_trajectories: 1
  workers: 1
  shards: 1
  shard: 0
  record_trajectories: 20
  record_setup_errors: false
