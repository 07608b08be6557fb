# A planar hovercraft with linear and cubic drag, declared in YAML (no class): the thrust
# f = u - K (x - goal) of an LQR about the origin, computed from the symbolic linearisation,
# plus the MPC's input u. Euler steps of η, so ∂f/∂x depends on the velocities only (the
# drag), and not affinely: the certificate (bound=liu_certified, lipschitz: certified)
# branches and bounds on (v_x, v_y) and leaves the position free.
name: drag_hovercraft
T: 30
x0: [2.2, 3.6, 0.0, 0.0]
states: [p_x, p_y, v_x, v_y]
inputs: [f_x, f_y]
params:
  mass: 1.0
  drag_linear: 0.2
  drag_cubic: 0.2
eta: 0.1
integrator: euler
u_max: 2.0
goal: [0.0, 0.0, 0.0, 0.0]
definitions:
  drag: drag_linear + drag_cubic * (v_x**2 + v_y**2)
rate:
  p_x: v_x
  p_y: v_y
  v_x: (f_x - drag * v_x) / mass
  v_y: (f_y - drag * v_y) / mass
stabiliser: {kind: lqr, q: [1.0, 1.0, 1.0, 1.0], r: [1.0, 1.0]}
lipschitz: certified
noise_variance:
  literal: 2.0e-4
  eta_squared: 2.0e-4
# the box the certificate holds on (and `estimated` samples): the speeds the task needs
lipschitz_region:
  low: [-0.5, -0.5, -1.5, -1.5]
  high: [3.0, 4.0, 1.5, 1.5]
