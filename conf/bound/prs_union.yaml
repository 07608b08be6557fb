# prs_union: the covariance-propagated reachable sets of stochastic MPC codes such as ETH's
# ampyc (pipeline/prs.py), all t at once by a union bound (level 1 - δ/T per step); sound only
# for linear dynamics with Gaussian noise.
name: prs_union
# rows: true also tightens the path constraints' rows (the state box) by a union over rows
# and t, one scalar Gaussian quantile per row (pipeline.prs.RowUnion): tighter than the
# ellipsoid's, for those rows only (refused with obstacles).
rows: false
