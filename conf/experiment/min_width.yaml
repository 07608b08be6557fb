# @package _global_
# The paper's Fig. 1(d), measured: for each (bound, δ) the narrowest gap width the
# MPC gets through, by bisection. A probe is a noise-free run of the gap scenario at one width;
# it is feasible as Thm 1 defines it: a verified plan at t = 0 (its fallbacks, solver misses,
# are kept beside it). Every probe is a job keyed by its config under probes/<hash>/: a killed
# experiment resumes where it was. Run it with
#   python -m pipeline.run experiment=min_width
# It writes min_width.parquet (one row per bisection), probes.parquet (every probe),
# min_width.png (the figure) and min_width.rrd (the recording) in its run dir, and the result
# table also to results/min_width.parquet.
defaults:
  - override /scenario: unicycle_gap
task: min_width
min_width:
  bounds: [liu, kohler, kohler_union]
  deltas: [1.0e-1, 1.0e-2, 1.0e-3, 1.0e-4, 1.0e-5, 1.0e-6, 1.0e-7, 1.0e-8, 1.0e-9, 1.0e-10]
  # the first bracket: a gap no tube gets through, one ours does (checked: a feasible lower
  # end is reported as such; an infeasible upper end grows by half up to max_high)
  low: 0.1
  high: 2.0
  max_high: 6.0
  tol: 0.01
  workers: 2
  table: results/min_width.parquet
mpc:
  # one trajectory per probe: nothing to re-use
  reuse_first_step: false
  # Thm 1 decides feasibility at t = 0: a probe without a first plan does not search on
  first_plan_only: true
sim:
  noise: false
hydra:
  run:
    dir: results/min_width_${now:%Y-%m-%d_%H-%M-%S}
