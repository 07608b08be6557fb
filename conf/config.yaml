# Top-level config of `python -m pipeline.run`. Every value is validated before work starts
# (pipeline/config.py); bad values exit with one line naming the field and the allowed range.
defaults:
  - system: unicycle
  - noise: gaussian
  - bound: liu
  # every MPC setting's default (a scenario's own mpc: block overrides them)
  - mpc: default
  # a scenario (e.g. scenario=unicycle_gap) makes the task the closed-loop MPC; without one
  # the task is the tube comparison
  - optional scenario: null
  # this file's values: before the presets, so that a preset's own (e.g. its
  # hydra.sweep.dir) wins over the defaults below
  - _self_
  # presets that override all of the above (e.g. experiment=feasibility for a sweep)
  - optional experiment: null

# Modules of your own imported before the config is validated: the bounds they register
# (@pipeline.tubes.register("mine")) become choices of bound= and tubes.compare (docs/own_system.md).
plugins: []
# Seed of every random number in a run.
seed: 0
# Failure probability δ of the guarantee, in (0, 1).
delta: 1.0e-3
# Horizon T (steps); defaults to the system's paper horizon.
T: ${system.T}
# Lipschitz constant L of f in x: paper | estimated | certified | a number >= 0 (THEORY
# sections 6 and 13).
# bound=liu_metric brings its own (the L_M of a fitted contraction metric) and ignores this.
# A system's block may name its default (a system with no paper value: lipschitz: estimated).
lipschitz: ${oc.select:system.lipschitz,paper}
# lipschitz: certified proves L on system.lipschitz_region (pipeline/certify): branch and
# bound stops once within `tol` of the largest sampled value, or after `budget` sub-boxes
certificate:
  tol: 1.0e-4
  budget: 20000
# A job whose output dir already holds complete, unaltered results of the same resolved
# config (done.json, pipeline/jobstore.py) is skipped; force=true recomputes it.
force: false

# Tube comparison (the task when no scenario is chosen): every bound's radius curve at δ, and
# the path width 2·max_t r_t vs δ.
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

hydra:
  run:
    dir: results/runs/${now:%Y-%m-%d_%H-%M-%S}_${system.name}
  sweep:
    dir: results/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    # the shards of a split Monte Carlo (sim.shards) merged into one run at the multirun's
    # end (pipeline/tasks/shards.py); nothing happens in a sweep without shards
    shards:
      _target_: pipeline.sweep.ShardMergeCallback
