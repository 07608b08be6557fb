# A kinematic bicycle (wheelbase 0.5 m) driving along a lane, in the frame of a reference
# point that moves along the lane at v_ref = 1 m/s: e_x and e_y are the position ahead of and
# beside that point, theta the heading against the lane, v the speed. Inputs are the
# acceleration and the steering angle; an LQR about the reference (e = 0, theta = 0,
# v = v_ref) adds its part to them. Why this frame: at a pose at rest no smooth stabiliser
# can be certified (the steering does nothing at v = 0, so the linearisation at the goal is
# uncontrollable and every metric's L_M >= 1; docs/robots.md). In motion the linearisation
# is controllable (the speed through e_x, the steering through theta and e_y), and the LQR
# makes the reference exponentially stable: a metric in which it contracts exists, and
# bound=liu_certified certifies one on the box below. Obstacles in this frame move with the
# reference: vehicles driving at v_ref (conf/scenario/bicycle_overtake.yaml).
name: bicycle_platoon
T: 120
x0: [-0.9, 0.0, 0.0, 1.0]
states: [e_x, e_y, theta, v]
inputs: [accel, steer]
params:
  wheelbase: 0.5
  v_ref: 1.0
eta: 0.05
integrator: rk4
input_box: {low: [-1.0, -0.3], high: [1.0, 0.3]}
goal: [0.0, 0.0, 0.0, 1.0]
rate:
  e_x: v * cos(theta) - v_ref
  e_y: v * sin(theta)
  theta: v * tan(steer) / wheelbase
  v: accel
stabiliser: {kind: lqr, q: [1.0, 1.0, 1.0, 1.0], r: [1.0, 1.0]}
lipschitz: certified
noise_variance:
  literal: 1.0e-8
  eta_squared: 1.0e-8
# the box the certificate holds on: from x0 to the reference, a swerve to the left, headings
# to 0.2 rad and speeds from 0.8 to 1.4 m/s (the stabiliser alone peaks at 1.36 catching up)
lipschitz_region:
  low: [-1.0, -0.1, -0.2, 0.8]
  high: [0.2, 0.45, 0.2, 1.4]
