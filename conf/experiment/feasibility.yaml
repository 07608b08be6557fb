# @package _global_
# Feasibility sweep (the paper's Fig. 1(d)): a noise-free nominal run decides whether the MPC of
# a bound at a δ finds a plan through a gap of width d_min. For example
#   python -m pipeline.run -m experiment=feasibility bound=liu,kohler,kohler_union \
#       delta=1e-1,1e-2,1e-3,1e-5,1e-8 scenario.d_min=0.6,0.8,1.04,1.5
# Every job writes its runs.parquet; at the end the rows are gathered into
# results/feasibility.parquet and results/feasibility.rrd (pipeline/sweep.py).
defaults:
  - override /scenario: unicycle_gap
  - override /hydra/launcher: joblib
mpc:
  # the sweep asks whether a plan exists (Thm 1: a verified plan at t = 0; fallbacks later
  # are solver misses, counted beside it): SCP to convergence searches harder per step than
  # one real-time iteration
  scheme: scp
  # one trajectory per job: nothing to re-use
  reuse_first_step: false
sim:
  noise: false
  n_trajectories: 1
  # a tube that leaves no room for X_f is an infeasible run, not an error
  record_setup_errors: true
hydra:
  # joblib's n_jobs defaults to every core; other launchers: hydra/launcher=local | slurm |
  # ray_local (conf/hydra/launcher/)
  sweep:
    dir: results/sweeps/feasibility_${now:%Y-%m-%d_%H-%M-%S}
  callbacks:
    gather:
      _target_: pipeline.sweep.GatherCallback
      name: feasibility
      out_dir: results
