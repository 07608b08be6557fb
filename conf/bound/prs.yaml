# prs: the covariance-propagated reachable sets of stochastic MPC codes such as ETH's ampyc
# (pipeline/prs.py), each time instant separately; sound only for linear dynamics with Gaussian noise.
name: prs
