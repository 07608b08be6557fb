# shaped_certified: the certified metric and L_M of liu_certified (conf/bound/liu_certified.yaml,
# every option the same), carrying the shaped tube (pipeline/shaped.py: the noise's whole
# covariance; the Liu tube kept where it is smaller) instead of the Liu tube.
defaults:
  - liu_certified
  - _self_
name: shaped_certified
