# The tight trajectory-level tube (Liu et al. 2025, Thm 5).
name: liu
eps: null   # ε in (0, 1); null: optimised
dt: null    # window Δt in 1..T; null: the one minimising max_t r_t
