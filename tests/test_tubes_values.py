"""Known values, branches, options and input checks of pipeline.tubes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import tubes
from pipeline.errors import ParameterError

UNICYCLE = {"L": 0.96, "sigma": math.sqrt(2e-4), "n": 3, "T": 30}


def test_known_value_liu_unicycle_eta_squared_reading():
    tube = tubes.compute("liu", delta=1e-5, dt=1, **UNICYCLE)
    assert tube.radii[-1] == pytest.approx(0.3134, abs=5e-5)
    assert tube.params["branch"] == "L<1"
    assert 0.9 < tube.params["eps"] < 1.0  # THEORY: optimum near 0.95


def test_known_value_kohler_unicycle():
    tube = tubes.compute("kohler", delta=0.02, **UNICYCLE)
    assert tube.radii[-1] == pytest.approx(0.5913, abs=5e-5)
    assert not tube.trajectory_level


def test_known_values_literal_reading_and_quadrotor():
    # THEORY section 9: literal unicycle noise needs 2 r_T ≈ 1.98 > 1.04 at δ = 1e-5
    literal = tubes.compute("liu", L=0.96, sigma=math.sqrt(2e-3), n=3, T=30, delta=1e-5)
    assert 2 * literal.radii[-1] == pytest.approx(1.98, abs=0.01)
    quad = {"L": 0.9985, "n": 6, "T": 2000, "delta": 1e-3}
    assert tubes.compute("liu", sigma=math.sqrt(5e-5), **quad).radii[-1] == pytest.approx(
        0.90, abs=0.01)
    assert tubes.compute("liu", sigma=math.sqrt(5e-8), **quad).radii[-1] == pytest.approx(
        0.029, abs=0.001)


def test_liu_formula_by_hand_with_windows():
    L, sigma, n, T, delta, eps, dt = 0.9, 0.1, 2, 10, 0.05, 0.7, 3
    tube = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta, eps=eps, dt=dt)
    e1, e2 = -math.log(1 - eps**2) / eps**2, 2 / eps**2
    windows = math.ceil(T / dt)  # 4 windows: dt does not divide T
    G = e1 * n + e2 * math.log(2 * windows / delta)
    for t in range(1, T + 1):
        expected = sigma * (math.sqrt((1 - L ** (2 * t)) / (1 - L**2))
                            + math.sqrt((L ** (-2 * (dt - 1)) - 1) / (L**-2 - 1))) * math.sqrt(G)
        assert tube.radii[t] == pytest.approx(expected, rel=1e-12)
    assert tube.radii[0] == 0.0


def test_liu_L_at_least_one_formula_and_exact_limit():
    sigma, n, T, delta, eps = 0.2, 3, 25, 1e-3, 0.9
    G = -math.log(1 - eps**2) / eps**2 * n + 2 / eps**2 * math.log(1 / delta)
    L = 1.05
    tube = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta, eps=eps)
    frac = (L ** (-2 * T) - 1) / (L**-2 - 1)
    expected = [L**t * sigma * math.sqrt(frac * G) for t in range(1, T + 1)]
    np.testing.assert_allclose(tube.radii[1:], expected, rtol=1e-12)
    at_one = tubes.compute("liu", L=1.0, sigma=sigma, n=n, T=T, delta=delta, eps=eps)
    np.testing.assert_allclose(at_one.radii[1:], sigma * math.sqrt(T * G), rtol=1e-14)
    for above in (1 + 1e-12, 1 + 1e-9, 1 + 1e-6):
        near = tubes.compute("liu", L=above, sigma=sigma, n=n, T=T, delta=delta, eps=eps)
        np.testing.assert_allclose(near.radii, at_one.radii, rtol=1e-4)
    assert at_one.params["branch"] == "L>=1" and at_one.params["dt"] is None


def test_liu_optimal_G_is_the_minimum():
    n, ell = 3, np.array([0.5, 2.0, 15.6, 80.0])
    G, eps = tubes.liu_optimal_G(n, ell)
    grid = np.linspace(1e-4, 1 - 1e-6, 200_001)
    for g, e, level in zip(G, eps, ell, strict=True):
        brute = tubes.liu_G(n, level, grid)
        assert g <= brute.min() * (1 + 1e-9)
        assert g == pytest.approx(tubes.liu_G(n, level, e), rel=1e-12)


def test_liu_auto_dt_minimises_max_radius():
    params = {"L": 0.5, "sigma": 1.0, "n": 2, "T": 40, "delta": 1e-3}
    auto = tubes.compute("liu", **params)
    fixed = [tubes.compute("liu", dt=dt, **params).max_radius for dt in range(1, 41)]
    assert auto.max_radius == pytest.approx(min(fixed), rel=1e-12)
    assert auto.params["dt"] == int(np.argmin(fixed)) + 1


def test_kohler_union_and_second_moment():
    L, sigma, n, T, delta = 0.9, 0.3, 4, 12, 0.01
    E = n * sigma**2 * (1 - L ** (2 * np.arange(T + 1))) / (1 - L**2)
    np.testing.assert_allclose(
        tubes.compute("kohler", L=L, sigma=sigma, n=n, T=T, delta=delta).radii,
        np.sqrt(E / delta), rtol=1e-12)
    union = tubes.compute("kohler_union", L=L, sigma=sigma, n=n, T=T, delta=delta)
    np.testing.assert_allclose(union.radii, np.sqrt(E * T / delta), rtol=1e-12)
    assert union.trajectory_level
    at_one = tubes.compute("kohler", L=1.0, sigma=sigma, n=n, T=T, delta=delta)
    np.testing.assert_allclose(at_one.radii, np.sqrt(n * sigma**2 * np.arange(T + 1) / delta))


def test_L_zero_is_handled():
    tube = tubes.compute("liu", L=0.0, sigma=1.0, n=2, T=5, delta=0.1)
    assert tube.params["dt"] == 1 and np.all(np.isfinite(tube.radii))
    np.testing.assert_allclose(tube.radii[1:], tube.radii[1])  # one step of noise, no memory


def test_registry_and_shapes():
    assert set(tubes.available()) >= {"liu", "kohler", "kohler_union", "empirical"}
    for name in ("liu", "kohler", "kohler_union"):
        tube = tubes.compute(name, delta=0.1, **UNICYCLE)
        assert tube.radii.shape == (31,) and tube.radii.dtype == float
        assert tube.guaranteed and tube.name == name


def test_empirical_tube_matches_quantile_and_rejects_small_samples():
    rng = np.random.default_rng(0)
    norms = np.abs(rng.standard_normal((1000, 6)))
    norms[:, 0] = 0.0
    tube = tubes.compute("empirical", L=1.0, sigma=1.0, n=1, T=5, delta=0.1, errors=norms,
                         shape="constant")
    inside = np.all(norms <= tube.radii, axis=1).mean()
    assert 0.9 <= inside <= 0.902
    assert not tube.guaranteed
    with pytest.raises(ParameterError, match="errors"):
        tubes.compute("empirical", L=1.0, sigma=1.0, n=1, T=5, delta=1e-4, errors=norms)
    with pytest.raises(ParameterError, match="errors"):
        tubes.compute("empirical", L=1.0, sigma=1.0, n=1, T=7, delta=0.1, errors=norms)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"delta": 0.0}, "delta"), ({"delta": 1.0}, "delta"), ({"delta": -0.1}, "delta"),
        ({"delta": "0.1"}, "delta"), ({"sigma": 0.0}, "sigma"), ({"sigma": -1.0}, "sigma"),
        ({"T": 0}, "T"), ({"T": 2.5}, "T"), ({"L": -0.1}, "L"), ({"n": 0}, "n"),
        ({"eps": 0.0}, "eps"), ({"eps": 1.0}, "eps"), ({"dt": 0}, "dt"), ({"dt": 31}, "dt"),
        ({"sigma": float("nan")}, "sigma"), ({"bogus": 1}, "bogus"),
    ],
)
def test_bad_input_names_the_field(changes, field):
    params = {**UNICYCLE, "delta": 0.1, **changes}
    with pytest.raises(ParameterError) as info:
        tubes.compute("liu", **params)
    assert field in str(info.value)


def test_unknown_bound():
    with pytest.raises(ParameterError, match=r"bound = 'nope'.*liu"):
        tubes.compute("nope", delta=0.1, **UNICYCLE)
