# The liu tube in a contraction metric certified on a box: metrics are fitted on
# Jacobians over the box, then each one's L_M is certified over the whole box and all of U by
# the system (the quadrotor: ∂f/∂x is independent of p and u and affine in (v, θ̇) for fixed
# θ, so the (v, θ̇) vertices on a θ grid plus a Lipschitz-in-θ margin bound the supremum).
# The MPC keeps the nominal in the box shrunk by the tube's shadow in every coordinate, so
# the actual state stays where L_M holds. Not a sampled lower bound: a certificate.
name: liu_certified
eps: null
dt: null
# the box (p_x, p_z, θ, v_x, v_z, θ̇); null: unbounded (the quadrotor's Jacobian does not
# depend on the position). Body-frame velocities, asymmetric: the task flies toward +x and
# -z (from (-1.5, 1) to the origin), and the contraction is hardest at the largest speeds,
# so the box gives speed only where the task needs it
box:
  low: [null, null, -0.3, -0.5, -2.0, -2.0]
  high: [null, null, 0.3, 2.0, 0.5, 2.0]
# θ spacing of the certificate's grid (the margin is linear in it)
grid: 1.0e-3
# θ spacing of the vertices the metrics are fitted on (where the supremum is attained)
fit_spacing: 0.1
metric:
  states: 200
  check_states: 20000
  conditions: [3, 10, 100, 1000]
  tol: 1.0e-5
  rounds: 2
  added: 100
  cache: results/cache/metrics
