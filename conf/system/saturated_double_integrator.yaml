# A damped double integrator whose thrust saturates: the LQR's thrust u - K (x - goal) is
# clipped to ±thrust_max before it acts (an actuator limit), Euler steps of η. ∂f/∂x is
# piecewise constant: the closed loop's A + B K where the thrust is inside its limits, the
# open loop's A where it saturates. The certificate (lipschitz: certified) bounds the two
# pieces separately on every sub-box across the switch, so it converges to the larger of
# their norms instead of the norm of their interval hull.
name: saturated_double_integrator
T: 40
x0: [1.5, 0.0]
states: [p, v]
inputs: [thrust]
params:
  thrust_max: 1.0
  damping: 0.3
eta: 0.1
integrator: euler
u_max: 0.5
goal: [0.0, 0.0]
rate:
  p: v
  v: clip(thrust, -thrust_max, thrust_max) - damping * v
stabiliser: {kind: lqr, q: [1.0, 1.0], r: [1.0]}
lipschitz: certified
noise_variance:
  literal: 1.0e-4
  eta_squared: 1.0e-4
lipschitz_region:
  low: [-2.0, -1.5]
  high: [2.0, 1.5]
