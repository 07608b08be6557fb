# prs_union: the covariance-propagated reachable sets of stochastic MPC codes such as ETH's
# ampyc (pipeline/prs.py), all t at once by a union bound (level 1 - δ/T per step); sound only
# for linear dynamics with Gaussian noise.
name: prs_union
