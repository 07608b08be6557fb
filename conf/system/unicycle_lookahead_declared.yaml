# The look-ahead unicycle's dynamics (system=unicycle_lookahead), declared in YAML: the body's
# speed and turn solved for exactly so that q+ = (1 - ηk) q + η ũ while the inversion is
# solvable, the saturated step beyond it. Steps and Jacobians equal the class's
# (tests/test_declared.py); the class adds what a declaration cannot say: the noise acting on
# the body, the exact error model (L = 1 - ηk, no sampling) and the solvability rows of the
# MPC. Declared, its tube comes from a Lipschitz constant of the whole state instead; its
# q-block is certified as 1 - ηk by pipeline/certify where the inversion is solvable.
name: unicycle_lookahead_declared
T: 30
x0: [2.3, 3.7732050807568877, 1.0471975511965976]
states: [q_x, q_y, theta]
inputs: [u_qx, u_qy]
angles: [theta]
params:
  eta: 0.1
  k: 0.4
  ell: 0.2
  max_turn: 1.2
  goal_x: 0.0
  goal_y: 0.0
u_max: 2.0
goal: [0.0, 0.0, 0.0]
definitions:
  a_x: u_qx - k * (q_x - goal_x)
  a_y: u_qy - k * (q_y - goal_y)
  along: eta * (cos(theta) * a_x + sin(theta) * a_y)
  # the sideways part of the step, as a sine of the turn; solvable while within sin(max_turn)
  wanted: eta * (-sin(theta) * a_x + cos(theta) * a_y) / ell
  limit: sin(max_turn)
  s: clip(wanted, -limit, limit)
  exact: abs(wanted) <= limit
next:
  q_x: q_x + eta * a_x if exact else q_x + along * cos(theta) - ell * s * sin(theta)
  q_y: q_y + eta * a_y if exact else q_y + along * sin(theta) + ell * s * cos(theta)
  theta: theta + asin(s)
# the body p = q - ℓ h(θ) avoids the obstacles
body: [q_x - ell * cos(theta), q_y - ell * sin(theta)]
lipschitz: estimated
noise_variance:
  literal: 2.0e-3
  eta_squared: 2.0e-4
lipschitz_region:
  low: [-0.5, -0.5, -3.141592653589793]
  high: [3.0, 4.0, 3.141592653589793]
