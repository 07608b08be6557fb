# A pole on a cart, balanced upright by an LQR about rest (theta = 0 is up): a frictionless
# cart and a uniform pole of half-length l, RK4 steps of eta. The MPC's input is a force added
# to the LQR's. The first two states are the cart's position and speed, so the scenario's
# obstacles live in the (x, v) phase plane: speed limits along the track
# (conf/scenario/cartpole_certified.yaml). The dynamics do not depend on x or v, so the
# certificate's box bounds only the angle and its rate.
# In the Euclidean norm the closed loop expands (certified L = 2.27 on the box below: the
# tube would grow like 2.27^t); bound=liu_certified finds a metric in which it contracts and
# certifies it on the box (pipeline/synthesis.py).
name: cartpole
T: 40
x0: [-1.0, 0.0, 0.0, 0.0]
states: [x, v, theta, omega]
inputs: [force]
params:
  cart_mass: 1.0
  pole_mass: 0.1
  half_length: 0.5
  gravity: 9.81
eta: 0.05
integrator: rk4
u_max: 2.0
goal: [0.0, 0.0, 0.0, 0.0]
definitions:
  total: cart_mass + pole_mass
  push: (force + pole_mass * half_length * omega**2 * sin(theta)) / total
  alpha: (gravity * sin(theta) - cos(theta) * push) / (half_length * (4.0 / 3.0 - pole_mass * cos(theta)**2 / total))
rate:
  x: v
  v: push - pole_mass * half_length * alpha * cos(theta) / total
  theta: omega
  omega: alpha
stabiliser: {kind: lqr, q: [1.0, 1.0, 10.0, 1.0], r: [1.0]}
lipschitz: certified
noise_variance:
  literal: 1.0e-6
  eta_squared: 1.0e-6
# the box the certificate holds on: from the start (x = -1) to the goal, the speeds, angles
# and rates the task needs (x and v are freed by the certificate: the Jacobian ignores them)
lipschitz_region:
  low: [-1.2, -0.6, -0.15, -0.6]
  high: [0.2, 0.6, 0.15, 0.6]
