# @package _global_
# The certificate task: the system's certified Euclidean L on system.lipschitz_region and the
# L_M of the metric bound=liu_certified synthesises on its box, in one table with the
# region, the sub-boxes, the gap, the seconds and the sub-box where each bound is largest
# (pipeline/tasks/certification.py). For declared systems.
defaults:
  - override /bound: liu_certified
task: certify
# certified from nothing, so that every column is this run's (no stored certificate)
bound:
  metric:
    cache: null
