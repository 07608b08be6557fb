# Planar quadrotor (paper Sec. IV-B), hover feed-forward + LQR about the goal (THEORY section 5).
name: quadrotor
T: 2000
x0: [-1.5, 1.0, 0.0, 0.0, 0.0, 0.0]
params:
  eta: 0.001
  g: 9.8
  arm: 0.25
  inertia: 0.035
  mass: 0.141
  u_max: 3.0
  # Q = diag(2.25, 2.25, 1, 1, 1, 1), R = I puts the slowest closed-loop mode at hover at
  # 0.99852, next to the paper's L ≈ 0.9985.
  lqr_q: [2.25, 2.25, 1.0, 1.0, 1.0, 1.0]
  lqr_r: [1.0, 1.0]
  goal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  paper_lipschitz: 0.9985
# The paper writes w ~ N(0, 0.05η I): literally 5e-5, or 0.05η² = 5e-8 (THEORY section 9).
noise_variance:
  literal: 5.0e-5
  eta_squared: 5.0e-8
lipschitz_region:
  low: [-3.0, -3.0, -0.5, -2.0, -2.0, -2.0]
  high: [3.0, 3.0, 0.5, 2.0, 2.0, 2.0]
