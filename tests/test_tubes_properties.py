"""Property tests (hypothesis) on the tube formulas."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import tubes

Ls = st.floats(0.0, 1.2)
sigmas = st.floats(1e-4, 10.0)
ns = st.integers(1, 8)
Ts = st.integers(1, 200)
deltas = st.floats(1e-12, 0.5)
BOUNDS = st.sampled_from(["liu", "kohler", "kohler_union"])


@given(BOUNDS, Ls, sigmas, ns, Ts, deltas)
def test_radius_starts_at_zero_and_is_finite(name, L, sigma, n, T, delta):
    radii = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=delta).radii
    assert radii.shape == (T + 1,)
    assert radii[0] == 0.0
    assert np.all(np.isfinite(radii)) and np.all(radii[1:] > 0)


@given(BOUNDS, Ls, sigmas, ns, Ts, deltas, deltas)
def test_radius_non_increasing_in_delta(name, L, sigma, n, T, d1, d2):
    small, large = sorted((d1, d2))
    options = {"dt": 1} if name == "liu" else {}  # pointwise at a fixed window
    r_small = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=small, **options).radii
    r_large = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=large, **options).radii
    assert np.all(r_small >= r_large * (1 - 1e-12))
    if name == "liu":  # with Δt chosen per δ, the erosion depth max_t r_t is still monotone
        a = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=small).max_radius
        b = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=large).max_radius
        assert a >= b * (1 - 1e-12)


@given(BOUNDS, Ls, sigmas, ns, Ts, deltas, st.floats(1e-3, 1e3))
def test_radius_proportional_to_sigma(name, L, sigma, n, T, delta, scale):
    base = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=delta).radii
    scaled = tubes.compute(name, L=L, sigma=sigma * scale, n=n, T=T, delta=delta).radii
    np.testing.assert_allclose(scaled, scale * base, rtol=1e-10)


@given(Ls, sigmas, ns, Ts, deltas, st.floats(1e-3, 0.999), st.integers(1, 200))
def test_optimised_eps_is_never_worse_than_a_fixed_eps(L, sigma, n, T, delta, eps, dt):
    dt = min(dt, T)
    opt = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta, dt=dt).radii
    fixed = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta, dt=dt, eps=eps).radii
    assert np.all(opt <= fixed * (1 + 1e-9))


@settings(max_examples=200)
@given(Ls, ns, Ts, deltas, deltas)
def test_liu_grows_like_sqrt_log_and_kohler_like_inverse_sqrt(L, n, T, d1, d2):
    small, large = sorted((d1, d2))
    liu_small = tubes.compute("liu", L=L, sigma=1.0, n=n, T=T, delta=small, dt=1).max_radius
    liu_large = tubes.compute("liu", L=L, sigma=1.0, n=n, T=T, delta=large, dt=1).max_radius
    # G(ℓ) is a minimum of functions affine in ℓ with G(0) >= 0, hence concave, so
    # G(ℓ1)/G(ℓ2) <= ℓ1/ℓ2 for ℓ1 >= ℓ2: the radius grows at most like sqrt(log(1/δ)).
    windows = T if L < 1 else 1
    factor = 2.0 if L < 1 else 1.0
    ell_small = math.log(factor * windows / small)
    ell_large = math.log(factor * windows / large)
    assert liu_small / liu_large <= math.sqrt(ell_small / ell_large) * (1 + 1e-9)
    k_small = tubes.compute("kohler", L=L, sigma=1.0, n=n, T=T, delta=small).max_radius
    k_large = tubes.compute("kohler", L=L, sigma=1.0, n=n, T=T, delta=large).max_radius
    assert math.isclose(k_small / k_large, math.sqrt(large / small), rel_tol=1e-9)


@given(st.floats(0.0, 0.999), sigmas, ns, st.integers(2, 400), deltas)
def test_liu_bounded_in_T_for_contracting_systems(L, sigma, n, T, delta):
    """For L < 1, T enters only through log(2T/δ) and a factor at most 1/sqrt(1 - L²)."""
    short = tubes.compute("liu", L=L, sigma=sigma, n=n, T=1, delta=delta, dt=1).max_radius
    long = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta, dt=1).max_radius
    ratio_g = (tubes.liu_optimal_G(n, math.log(2 * T / delta))[0]
               / tubes.liu_optimal_G(n, math.log(2 / delta))[0]).item()
    assert long <= short * math.sqrt(ratio_g / (1 - L * L)) * (1 + 1e-9)
