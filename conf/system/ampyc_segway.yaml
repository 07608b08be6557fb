# ETH's ampyc segway (its SMPCParams example, ampyc 0.0.3), linearised and stabilised by the
# tube feedback its compute_prs returns, K = [-13.058, -9.451]: x⁺ = (A + B K) x + B u with
# A = [[1, 0.1], [0.35462, 0.85]], B = [0, 0.1]ᵀ. A + BK has spectral radius 0.905 but
# ‖A + BK‖₂ = 1.387: Euclidean tubes explode, a metric's do not. Gaussian noise N(0, 5e-4 I),
# T = 40; ampyc's constraints: |x1| <= 30°, |x2| <= 45°, |u| <= 5.
name: ampyc_segway
T: 40
x0: [0.1, 0.0]
states: [angle, rate]
inputs: [u]
params:
  k1: -13.058
  k2: -9.451
input_box: {low: [-5.0], high: [5.0]}
goal: [0.0, 0.0]
next:
  angle: angle + 0.1 * rate
  rate: 0.35462 * angle + 0.85 * rate + 0.1 * (k1 * angle + k2 * rate + u)
lipschitz: estimated
noise_variance:
  literal: 5.0e-4
  eta_squared: 5.0e-4
lipschitz_region:
  low: [-0.5236, -0.7854]
  high: [0.5236, 0.7854]
