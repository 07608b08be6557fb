# Slurm through the Hydra submitit launcher (pip install -e '.[cluster]'), e.g.
#   python -m pipeline.run -m experiment=feasibility hydra/launcher=slurm \
#       hydra.launcher.partition=cpu bound=liu,kohler delta=1e-1,1e-2,1e-3
# One job per array task; each job is one config of the sweep and keyed by its config hash,
# so re-submitting the same sweep (same hydra.sweep.dir) runs only what is missing.
defaults:
  - submitit_slurm

timeout_min: 120
nodes: 1
tasks_per_node: 1
# two worker processes for a Monte Carlo job (sim.workers=2); feasibility jobs use one
cpus_per_task: 2
mem_gb: 4
array_parallelism: 64
# one thread per process: the processes are the parallelism (see pipeline/montecarlo.py)
setup:
  - export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1
