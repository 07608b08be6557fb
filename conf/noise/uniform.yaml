# w ~ U[-a, a] per coordinate; σ = a (Hoeffding). With half_width null, a = sqrt of the
# chosen reading's variance, so the tube sees the same σ as for the Gaussian.
kind: uniform
reading: eta_squared
variance: null
half_width: null
