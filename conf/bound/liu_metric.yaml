# The liu tube in the norm of a contraction metric M (pipeline/metric.py): the
# Jacobians ∂f/∂x sampled over system.lipschitz_region and all of U contract by L_M in
# ‖e‖_M = sqrt(eᵀMe), the noise is σ_M = sqrt(λ_max(M)) σ, and the tube is the ellipsoid
# {eᵀMe <= r_t²}: obstacles are inflated by its shadow on the positions. It replaces the
# `lipschitz` choice (L is L_M, sampled: a lower bound on the supremum, checked along every
# run's visited states).
name: liu_metric
eps: null   # ε in (0, 1); null: optimised
dt: null    # window Δt in 1..T; null: the one minimising max_t r_t
metric:
  states: 200          # random states the SDP is fitted on (× the 2^p vertices of U)
  check_states: 20000  # independent states L_M is re-checked on
  # caps κ on cond(M); the fit whose tube erodes the positions least is used
  conditions: [3, 10, 100, 1000]
  tol: 1.0e-3          # bisection tolerance on L
  # refits, each after moving the `added` worst-contracting checking Jacobians into the fit
  # (the worst Jacobians are rare: a random fitting sample alone misses them)
  rounds: 2
  added: 100
  cache: results/cache/metrics   # fits are re-used for the same inputs and code; null: none
