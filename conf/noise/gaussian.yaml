# w ~ N(0, variance · I); σ² = variance exactly.
kind: gaussian
# Which of the paper's readings sets the variance when `variance` is null: literal | eta_squared.
reading: eta_squared
variance: null
half_width: null
