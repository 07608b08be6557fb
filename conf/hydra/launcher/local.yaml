# submitit's local executor (pip install -e '.[cluster]'): each job in its own process, as on
# a cluster, on this machine; the way to try a Slurm sweep before submitting it.
defaults:
  - submitit_local

timeout_min: 60
nodes: 1
tasks_per_node: 1
cpus_per_task: 1
mem_gb: 4
