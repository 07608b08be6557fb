# Empirical tube from simulated error samples (THEORY section 4): a ground truth, not a guarantee.
name: empirical
eps: null
dt: null
