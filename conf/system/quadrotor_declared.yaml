# The paper's planar quadrotor (system=quadrotor), declared in YAML: body-frame velocities,
# hover thrust m_q g inside the expressions, and the LQR about the goal computed from the
# symbolic linearisation (tests/test_declared.py checks it against pipeline/systems/quadrotor.py).
name: quadrotor_declared
T: 2000
x0: [-1.5, 1.0, 0.0, 0.0, 0.0, 0.0]
states: [p_x, p_z, theta, v_x, v_z, theta_dot]
inputs: [u_thrust, u_torque]
params:
  g: 9.8
  arm: 0.25
  inertia: 0.035
  mass: 0.141
eta: 0.001
integrator: euler
u_max: 3.0
goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
paper_lipschitz: 0.9985
rate:
  p_x: v_x * cos(theta) - v_z * sin(theta)
  p_z: v_x * sin(theta) + v_z * cos(theta)
  theta: theta_dot
  v_x: v_z * theta_dot - g * sin(theta)
  v_z: -v_x * theta_dot - g * cos(theta) + g + u_thrust / mass
  theta_dot: arm / inertia * u_torque
# the inputs become u - K (x - goal); Q, R as system=quadrotor (slowest mode 0.99852)
stabiliser:
  kind: lqr
  q: [2.25, 2.25, 1.0, 1.0, 1.0, 1.0]
  r: [1.0, 1.0]
noise_variance:
  literal: 5.0e-5
  eta_squared: 5.0e-8
lipschitz_region:
  low: [-3.0, -3.0, -0.5, -2.0, -2.0, -2.0]
  high: [3.0, 3.0, 0.5, 2.0, 2.0, 2.0]
