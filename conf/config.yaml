# Top-level config of `python -m pipeline.run`. Every value is validated before work starts
# (pipeline/config.py); bad values exit with one line naming the field and the allowed range.
defaults:
  - system: unicycle
  - noise: gaussian
  - bound: liu
  - experiment: tubes
  # a scenario (e.g. scenario=unicycle_gap) switches the task to the closed-loop MPC
  - optional scenario: null
  - _self_

# Seed of every random number in a run.
seed: 0
# Failure probability δ of the guarantee, in (0, 1).
delta: 1.0e-3
# Horizon T (steps); defaults to the system's paper horizon.
T: ${system.T}
# Lipschitz constant L of f in x: paper | estimated | a number >= 0 (THEORY section 6).
lipschitz: paper

hydra:
  run:
    dir: results/runs/${now:%Y-%m-%d_%H-%M-%S}_${system.name}
  sweep:
    dir: results/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
