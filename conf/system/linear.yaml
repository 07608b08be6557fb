# A linear test system x+ = A x + B u: the error obeys e+ = A e + w exactly.
# A is non-normal with ‖A‖₂ = 0.9 (spectral radius 0.8).
name: linear
T: 50
x0: [1.0, 1.0]
params:
  A: [[0.8, 0.18888888888888889], [0.0, 0.8]]
  B: [[0.0], [1.0]]
  u_max: 1.0
noise_variance:
  literal: 1.0e-3
  eta_squared: 1.0e-3
lipschitz_region:
  low: [-2.0, -2.0]
  high: [2.0, 2.0]
