# The unicycle steered through its look-ahead point q = p + ℓ(cos θ, sin θ): each step the
# body's speed and turn are solved for exactly so that q+ = (1 - ηk) q + η ũ. The q-error is
# then exactly linear (L = 1 - ηk, no sampling), the noise on q is sub-Gaussian with
# σ_q² = (1 + ℓ²) σ² plus a bias of at most ℓσ²/2 per step (README, theory;
# pipeline/systems/unicycle_lookahead.py). State (q_x, q_y, θ), input ũ (a velocity for q).
name: unicycle_lookahead
T: 30
# the paper's start, body p0 = (2.2, 3.6) heading π/3, as (q0, θ0) with ℓ = 0.2
x0: [2.3, 3.7732050807568877, 1.0471975511965976]
params:
  eta: 0.1
  # k = 0.4: L = 1 - ηk = 0.96, the paper's value (here exact)
  gain: 0.4
  lookahead: 0.2
  # at most 1.2 rad of heading change per step (ω <= 12 rad/s)
  max_turn: 1.2
  u_max: 2.0
  goal: [0.0, 0.0]
  # the solvability disc ‖ũ - k q‖ <= ℓ sin(max_turn)/η as an inscribed 16-gon in the MPC
  sides: 16
# the noise acts on the body (p, θ), as for the paper's unicycle (THEORY section 9)
noise_variance:
  literal: 2.0e-3
  eta_squared: 2.0e-4
# not sampled (L is exact); kept for the reports that draw the region
lipschitz_region:
  low: [-0.5, -0.5, -3.141592653589793]
  high: [3.0, 4.0, 3.141592653589793]
