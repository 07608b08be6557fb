# The liu tube in a contraction metric certified on a box (issue 14): metrics are fitted on
# Jacobians over the box, then each one's L_M is certified over the whole box and all of U by
# the system (the quadrotor: ∂f/∂x is independent of p and u and affine in (v, θ̇) for fixed
# θ, so the (v, θ̇) vertices on a θ grid plus a Lipschitz-in-θ margin bound the supremum).
# The MPC keeps the nominal in the box shrunk by the tube's shadow in every coordinate, so
# the actual state stays where L_M holds. Not a sampled lower bound: a certificate.
name: liu_certified
eps: null
dt: null
# the box (p_x, p_z, θ, v_x, v_z, θ̇); null: unbounded (the quadrotor's Jacobian does not
# depend on the position)
box:
  low: [null, null, -0.3, -1.3, -1.3, -1.2]
  high: [null, null, 0.3, 1.3, 1.3, 1.2]
# θ spacing of the certificate's grid (the margin is linear in it)
grid: 1.0e-3
metric:
  states: 200
  check_states: 20000
  conditions: [3, 10, 100, 1000]
  tol: 1.0e-3
  rounds: 2
  added: 100
  cache: results/cache/metrics
