# Slurm through submitit (pip install -e '.[cluster]'), e.g.
#   python -m pipeline.run -m experiment=feasibility hydra/launcher=slurm \
#       hydra.launcher.partition=cpu bound=liu,kohler delta=1e-1,1e-2,1e-3
#   python -m pipeline.run -m scenario=unicycle_gap sim.n_trajectories=30000 sim.workers=2 \
#       sim.shards=10 'sim.shard=range(0,10)' hydra/launcher=slurm hydra.sweep.dir=results/mc30k
# One array task per job, each keyed by its config hash (pipeline/tasks/jobstore.py); our
# launcher (pipeline/slurm.py) submits only the jobs whose results are not complete yet and
# bounds its wait, so a killed or re-submitted sweep with the same hydra.sweep.dir resumes.
# The checkout, its .venv and hydra.sweep.dir must be on a filesystem every node sees.
_target_: hydra_plugins.erosion_mpc_slurm.ResumableSlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
name: ${hydra.job.name}
timeout_min: 120
nodes: 1
tasks_per_node: 1
# one core per Monte Carlo worker process (sim.workers; 1 for jobs without a scenario)
cpus_per_task: ${oc.select:sim.workers,1}
mem_gb: 4
partition: null
# your site's accounting: hydra.launcher.account=... hydra.launcher.qos=...
account: null
qos: null
array_parallelism: 64
max_num_timeout: 0
signal_delay_s: 120
additional_parameters: {}
# one thread per process: the processes are the parallelism (pipeline/sim/montecarlo.py)
setup:
  - export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1
# give up waiting after this long (the tasks keep running; a re-run collects them), and
# report a task that is neither done nor queued for gone_grace_s as lost (e.g. cancelled
# while pending)
wait_limit_min: 1440
poll_s: 5
gone_grace_s: 30
