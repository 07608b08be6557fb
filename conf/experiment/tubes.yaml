# @package _global_
# Tube comparison: every bound's radius curve at δ, and the path width 2·max_t r_t vs δ.
task: tubes
tubes:
  compare: [liu, kohler, kohler_union, empirical]
  # log-spaced δ grid for the width-vs-δ panel (the axes of the paper's Fig. 1(d))
  delta_min: 1.0e-8
  delta_max: 1.0e-1
  delta_points: 29
  # stabiliser-only (u = 0) error samples for the empirical tube
  empirical_samples: 20000
  # a path width to draw for reference (the paper's d_min = 1.04 for the unicycle); null: none
  reference_width: null
