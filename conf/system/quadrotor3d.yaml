# A quadrotor in 3D: twelve states (world-frame position and velocity, Z-Y-X Euler angles,
# body rates with the gyroscopic terms), thrust and three torques added to an LQR's about
# hover, RK4 steps of 0.02 s. Its Euclidean L on the box below is 2.14 (the Euclidean tube
# grows like 2.14^t); a metric in which it contracts is certified there with the
# second-order bound (docs/robots.md, docs/bounds.md):
#   erosion-mpc system=quadrotor3d experiment=tubes bound=liu_certified \
#     bound.second_order=true bound.budget=3000 bound.refits=2 \
#     'bound.metric.conditions=[100]' bound.metric.tol=1e-3
# certified L_M 0.99669 (cond(M) = 100), r_T = 0.0728 at δ = 1e-3 (docs/robots.md: time).
# The box is where the certificate holds: tilts to 0.15 rad, rates to 0.5 rad/s, speeds to
# 1 m/s (the first-order bound certified 1.0742 on a box twice as wide in the angles and
# rates; the second-order one 1.0108 there). Through a gap: scenario=quadrotor3d_gap.
name: quadrotor3d
T: 150
# half a metre from hover: the stabiliser's path from here stays in the box
x0: [-0.5, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
states: [p_x, p_y, p_z, v_x, v_y, v_z, phi, theta, psi, w_x, w_y, w_z]
inputs: [thrust, tau_x, tau_y, tau_z]
params:
  mass: 0.5
  gravity: 9.81
  inertia_x: 0.0049
  inertia_y: 0.0049
  inertia_z: 0.0088
eta: 0.02
integrator: rk4
input_box:
  low: [-0.5, -0.01, -0.01, -0.005]
  high: [0.5, 0.01, 0.01, 0.005]
goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
definitions:
  # the rotor thrust: hover plus the input (the LQR's correction added to it)
  lift: (mass * gravity + thrust) / mass
  # the body z axis in the world frame, R e3 for Z-Y-X Euler angles
  up_x: cos(phi) * sin(theta) * cos(psi) + sin(phi) * sin(psi)
  up_y: cos(phi) * sin(theta) * sin(psi) - sin(phi) * cos(psi)
  up_z: cos(phi) * cos(theta)
  # body rates to Euler-angle rates
  turn: w_y * sin(phi) + w_z * cos(phi)
rate:
  p_x: v_x
  p_y: v_y
  p_z: v_z
  v_x: lift * up_x
  v_y: lift * up_y
  v_z: lift * up_z - gravity
  phi: w_x + turn * tan(theta)
  theta: w_y * cos(phi) - w_z * sin(phi)
  psi: turn / cos(theta)
  w_x: ((inertia_y - inertia_z) * w_y * w_z + tau_x) / inertia_x
  w_y: ((inertia_z - inertia_x) * w_x * w_z + tau_y) / inertia_y
  w_z: ((inertia_x - inertia_y) * w_x * w_y + tau_z) / inertia_z
stabiliser:
  kind: lqr
  q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
  r: [1.0, 100.0, 100.0, 100.0]
lipschitz: certified
noise_variance:
  literal: 1.0e-8
  eta_squared: 1.0e-8
lipschitz_region:
  low: [-2.3, -0.6, -0.3, -0.3, -0.4, -0.3, -0.15, -0.15, -0.05, -0.5, -0.5, -0.15]
  high: [0.3, 0.6, 0.3, 1.0, 0.4, 0.3, 0.15, 0.15, 0.05, 0.5, 0.5, 0.15]
