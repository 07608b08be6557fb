# The paper's unicycle with the Aicardi stabiliser (system=unicycle), declared in YAML: the
# same dynamics as pipeline/systems/unicycle.py, as expressions (tests/test_declared.py checks
# that steps, Jacobians and closed loops agree). Euler step η of the continuous rate.
name: unicycle_declared
T: 30
x0: [2.2, 3.6, 1.0471975511965976]
states: [p_x, p_y, theta]
inputs: [u_v, u_omega]
angles: [theta]
params:
  gamma: 0.4
  k: 1.0
  h: 1.0
  goal_x: 0.0
  goal_y: 0.0
eta: 0.1
integrator: euler
u_max: 2.0
goal: [0.0, 0.0, 0.0]
paper_lipschitz: 0.96
definitions:
  dx: p_x - goal_x
  dy: p_y - goal_y
  e2: dx**2 + dy**2
  # at the goal the polar angle is undefined: the stabiliser stops driving there
  at_goal: e2 < 1e-18
  e: if_else(at_goal, 0, sqrt(e2))
  phi: if_else(at_goal, 0, atan2(-dy, -dx))
  alpha: wrap(phi - theta)
  # cos α sin α / α = sin 2α / 2α, by its series near α = 0
  sinc2: if_else(abs(alpha) < 1e-4, 1 - 2 * alpha**2 / 3, sin(2 * alpha) / (2 * alpha))
  v_st: gamma * cos(alpha) * e
  omega_st: k * alpha + gamma * sinc2 * (alpha + h * phi)
rate:
  p_x: (v_st + u_v) * cos(theta)
  p_y: (v_st + u_v) * sin(theta)
  theta: omega_st + u_omega
noise_variance:
  literal: 2.0e-3
  eta_squared: 2.0e-4
lipschitz_region:
  low: [0.5, 0.5, -3.141592653589793]
  high: [3.0, 4.0, 3.141592653589793]
