# Unicycle with the Aicardi stabiliser (paper Sec. IV-A, THEORY section 5).
name: unicycle
T: 30
x0: [2.2, 3.6, 1.0471975511965976]   # (p_x, p_y, θ) = (2.2, 3.6, π/3)
params:
  eta: 0.1
  # Stabiliser gains (the paper does not give them): γ = 0.4 makes the radial mode
  # 1 - ηγ = 0.96, the paper's L; k and h are Aicardi's heading gains (both > 0).
  gamma: 0.4
  k: 1.0
  h: 1.0
  u_max: 2.0
  goal: [0.0, 0.0]
  paper_lipschitz: 0.96
# The paper writes w ~ N(0, 0.02η): read literally the variance is 0.02η = 2e-3; read as
# 0.02η² it is 2e-4 (THEORY section 9). `noise.reading` picks one.
noise_variance:
  literal: 2.0e-3
  eta_squared: 2.0e-4
# State box for `lipschitz: estimated`: the displayed region, kept 0.5 away from the goal,
# where the polar stabiliser is singular (‖∂f/∂x‖ grows like 1/‖p‖).
lipschitz_region:
  low: [0.5, 0.5, -3.141592653589793]
  high: [3.0, 4.0, 3.141592653589793]
# Further boxes the Lipschitz report samples: this one holds the goal, where the polar
# stabiliser is singular, to show how the sampled maximum grows there.
report_regions:
  - label: with the goal
    low: [-0.5, -0.5, -3.141592653589793]
    high: [3.0, 4.0, 3.141592653589793]
