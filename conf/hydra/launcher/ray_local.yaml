# The Hydra Ray launcher on a local Ray instance (pip install -e '.[cluster]' and
# pip install hydra-ray-launcher); point ray.init at a cluster with
# hydra.launcher.ray.init.address=ray://HOST:10001.
defaults:
  - ray

ray:
  init:
    num_cpus: 2
  remote:
    num_cpus: 1
