"""The shaped tube (pipeline/shaped.py): its formula, its shortcuts' direction, its coverage.

Each check can fail: the one-step radius is recomputed from the closed form, the monotone
shortcut past the exact chains must never fall below the exact chains, and Monte Carlo
coverage is checked for Gaussian and for non-Gaussian (Rademacher) noise, for one Jacobian
and for a nonlinear map in a metric. On ampyc's segway the tube must stay within 2.5× of the
exact joint quantile in both constraint rows.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pipeline import shaped, tubes
from pipeline.errors import ParameterError
from pipeline.sim.statistics import clopper_pearson

SEGWAY = np.array([[1.0, 0.1], [0.35462 - 1.3058, 0.85 - 0.9451]])


def _covariance(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(n, n))
    return F @ F.T / n + 0.05 * np.eye(n)


def _simulate(step, noise_draw, n: int, T: int, samples: int, rng) -> np.ndarray:
    """Errors e_0..e_T of ``samples`` trajectories, shape (samples, T + 1, n)."""
    e = np.zeros((samples, T + 1, n))
    for t in range(T):
        e[:, t + 1] = step(e[:, t]) + noise_draw(rng, samples)
    return e


def _inside_all_t(tube: tubes.Tube, errors: np.ndarray) -> int:
    norms = np.sqrt(np.einsum("stn,nm,stm->st", errors, tube.weight, errors))
    return int(np.all(norms <= tube.radii[None, :] + 1e-12, axis=1).sum())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 3),
       delta=st.sampled_from([0.1, 0.01, 1e-4]), T=st.integers(1, 12))
def test_one_step_radius_is_the_closed_form(seed, n, delta, T):
    """At t = 1 the chain is ``R_1 = Σ_w/ε²``: ``r_1² = 2(-n/2 log(1-ε²) + log(T/δ)) λ/ε²``
    with ``λ = λ_max(W^½ Σ_w W^½)``, minimised over the ε² grid."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(n, n)) * 0.6
    noise = _covariance(seed, n)
    tube = shaped.jacobian_tube(J, noise, T, delta, guaranteed=True)
    if tube.params["chain"] == "liu":
        return  # the Liu tube was smaller in its largest radius: nothing of the chain kept
    root = shaped.symmetric_root(tube.weight)
    lam = np.linalg.eigvalsh(root @ noise @ root).max()
    e2 = shaped.EPS_GRID
    expected = np.sqrt(np.min(2 * (-n / 2 * np.log1p(-e2) + np.log(T / delta)) * lam / e2))
    assert tube.radii[0] == 0.0
    assert tube.radii[1] == pytest.approx(expected, rel=1e-9)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 3), T=st.integers(3, 30),
       scale=st.floats(0.2, 1.3))
def test_the_shortcut_past_the_exact_chains_never_undercuts_them(seed, n, T, scale):
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(n, n)) * scale / np.sqrt(n)
    # past a growth of 1e3 over the horizon Σ̄ spans 1e6 and more, and rounding drops points
    # of the ε grid from the exact chains that the shortcut keeps: the exact tube is then
    # not the reference (both still cover: the regression test below)
    assume(np.max(np.abs(np.linalg.eigvals(J))) ** T < 1e3)
    noise = _covariance(seed + 1, n)
    tube_exact = shaped.jacobian_tube(J, noise, T, 0.01, guaranteed=True)
    with mock.patch.object(shaped, "EXACT_CHAINS", 2):
        tube_short = shaped.jacobian_tube(J, noise, T, 0.01, guaranteed=True)
    if "liu" in (tube_exact.params["chain"], tube_short.params["chain"]):
        return
    assert np.all(tube_short.radii >= tube_exact.radii * (1 - 1e-9))


def test_an_expanding_error_is_covered_by_both_the_exact_and_the_shortcut_chains():
    """Spectral radius 1.76 over 18 steps (found by the property test above): the exact
    chains lose points of the ε grid to rounding, so the shortcut's tube is smaller at some
    t; both must still hold every t at once in 200 000 Gaussian error trajectories."""
    seed, n, T = 282, 3, 18
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(n, n)) * 1.21875 / np.sqrt(n)
    noise = _covariance(seed + 1, n)
    exact = shaped.jacobian_tube(J, noise, T, 0.01, guaranteed=True)
    with mock.patch.object(shaped, "EXACT_CHAINS", 2):
        short = shaped.jacobian_tube(J, noise, T, 0.01, guaranteed=True)
    chol = np.linalg.cholesky(noise)
    for tube in (exact, short):
        e, out = np.zeros((200_000, n)), np.zeros(200_000, dtype=bool)
        for t in range(1, T + 1):
            e = e @ J.T + rng.standard_normal(e.shape) @ chol.T
            out |= np.sqrt(np.einsum("si,ij,sj->s", e, tube.weight, e)) > tube.radii[t]
        assert out.mean() <= 0.01, out.mean()


def _coverage_check(tube: tubes.Tube, errors: np.ndarray) -> tuple[int, float]:
    inside = _inside_all_t(tube, errors)
    _, high = clopper_pearson(inside, errors.shape[0])
    return inside, high


def test_gaussian_coverage_of_one_jacobian_all_t():
    rng = np.random.default_rng(3)
    noise = 5e-4 * np.eye(2)
    delta, T = 0.2, 40
    tube = shaped.jacobian_tube(SEGWAY, noise, T, delta, guaranteed=True)
    assert tube.params["chain"].startswith("matrix")
    chol = np.linalg.cholesky(noise)
    errors = _simulate(lambda e: e @ SEGWAY.T,
                       lambda r, s: r.standard_normal((s, 2)) @ chol.T, 2, T, 20000, rng)
    _, high = _coverage_check(tube, errors)
    assert high >= 1 - delta
    # and not vacuous: a tube 0.6 times as wide misses more than δ
    narrow = tubes.Tube(name="narrow", radii=0.6 * tube.radii, trajectory_level=True,
                        guaranteed=False, delta=delta, weight=tube.weight)
    _, high_narrow = _coverage_check(narrow, errors)
    assert high_narrow < 1 - delta


def test_rademacher_coverage_with_the_scalar_proxy():
    """Sign noise ±a on each coordinate is sub-Gaussian with proxy a² I (not Gaussian)."""
    rng = np.random.default_rng(4)
    J = np.array([[0.9, 0.4], [-0.3, 0.7]])
    a, delta, T = 0.1, 0.2, 30
    tube = shaped.jacobian_tube(J, a**2 * np.eye(2), T, delta, guaranteed=True)
    errors = _simulate(lambda e: e @ J.T,
                       lambda r, s: a * r.choice([-1.0, 1.0], size=(s, 2)), 2, T, 20000, rng)
    _, high = _coverage_check(tube, errors)
    assert high >= 1 - delta


def test_metric_coverage_on_a_nonlinear_map():
    """e⁺ = A e + 0.15 sin(e) (the error of x⁺ = A x + 0.15 sin x with a shared input):
    every Jacobian A + 0.15 diag(cos) contracts in the identity metric by ‖A‖ + 0.15."""
    rng = np.random.default_rng(5)
    A = np.array([[0.6, 0.2], [-0.1, 0.5]])
    L = float(np.linalg.norm(A, 2)) + 0.15
    noise = np.array([[4e-3, 1e-3], [1e-3, 1e-3]])
    delta, T = 0.2, 30
    tube = shaped.metric_tube(np.eye(2), L, noise, T, delta)
    # the shape-matched noise beats √λmax: the Liu tube in the same norm is wider
    liu = tubes.compute("liu", L=L, sigma=float(np.sqrt(np.linalg.eigvalsh(noise).max())),
                        n=2, T=T, delta=delta)
    assert tube.max_radius < liu.max_radius
    chol = np.linalg.cholesky(noise)
    x_nominal = np.zeros(2)
    X = np.zeros((20000, 2))
    errors = np.zeros((20000, T + 1, 2))
    for t in range(T):
        X = X @ A.T + 0.15 * np.sin(X) + rng.standard_normal(X.shape) @ chol.T
        x_nominal = A @ x_nominal + 0.15 * np.sin(x_nominal)
        errors[:, t + 1] = X - x_nominal
    _, high = _coverage_check(tube, errors)
    assert high >= 1 - delta


def test_ampyc_segway_within_two_and_a_half_times_the_exact_joint_quantile(load_config):
    from pipeline.assemble import build_model
    from pipeline.report.peers import exact_quantiles, tightening

    for delta in (0.1, 0.001):
        cfg = load_config("system=ampyc_segway", "bound=shaped", f"delta={delta}")
        model = build_model(cfg)
        assert model.tube.guaranteed and "proved on its tape" in model.lipschitz_source
        covariance = 5e-4 * np.eye(2)
        exact = exact_quantiles(SEGWAY, covariance, cfg.T, (delta,), 60_000, seed=1)
        tightest = tightening(model.tube)
        # within 2.5x even of the tighter of the two references
        assert np.all(tightest / exact.box[delta] <= 2.5), tightest / exact.box[delta]
        # a sound tube of one box's shape for all t cannot beat that box's exact quantile
        assert np.all(tightest / exact.box[delta] >= 1.0), tightest / exact.box[delta]


def test_a_nonlinear_declared_system_gets_the_metric_tube(load_config):
    from pipeline.assemble import build_model

    cfg = load_config("system=saturated_double_integrator", "bound=shaped", "delta=0.01",
                      "bound.metric.conditions=[10]", "bound.metric.cache=null",
                      "bound.metric.states=50", "bound.metric.check_states=2000")
    model = build_model(cfg)
    assert model.metric is not None
    assert model.tube.params["kind"] == "metric"
    assert "shaped in a metric" in model.lipschitz_source


@pytest.mark.parametrize("n, L, T", [(3, 1.0, 150), (3, 0.99, 200), (6, 1.0008, 200)])
def test_lost_chains_past_the_shortcut_never_raise(n, L, T):
    """Chains that die (NaN) before the shortcut used to reach LAPACK, which raises for
    n >= 3; the tube must come back (shaped or Liu), finite."""
    tube = shaped.metric_tube(np.eye(n), L, np.eye(n), T, 0.01)
    assert np.all(np.isfinite(tube.radii)) and tube.radii[0] == 0.0


def test_an_overflowing_expanding_error_falls_back_on_liu():
    rng = np.random.default_rng(7)
    J = np.diag([1.2, 1.19, 0.5]) + 0.05 * rng.normal(size=(3, 3))
    F = rng.normal(size=(3, 2))
    noise = F @ F.T + 1e-9 * np.eye(3)  # nearly rank 2
    tube = shaped.jacobian_tube(J, noise, 60, 0.01, guaranteed=True)
    assert np.all(np.isfinite(tube.radii))


def test_a_rank_deficient_noise_keeps_the_shaped_chain_and_zero_noise_is_refused():
    J = 0.9 * np.eye(2)
    tube = shaped.jacobian_tube(J, np.diag([1.0, 0.0]), 20, 0.05, guaranteed=True)
    assert tube.params["chain"].startswith("matrix")
    with pytest.raises(ParameterError, match="positive semidefinite"):
        shaped.jacobian_tube(J, np.zeros((2, 2)), 20, 0.05, guaranteed=True)


@pytest.mark.slow
def test_the_shaped_tube_in_a_certified_metric(load_config, tmp_path):
    """bound=shaped_certified: liu_certified's certificate (one store, the same metric and
    L_M) carrying the shaped tube, guaranteed, never wider than the Liu tube, narrower at T,
    above the Monte Carlo quantile and consistent with its coverage check, in its own norm."""
    from pipeline.assemble import build_model
    from pipeline.tasks.tube_comparison import compare

    fast = ("bound.budget=5000", "bound.metric.conditions=[100]", "bound.refits=2",
            "bound.metric.tol=1e-3", f"bound.metric.cache={tmp_path}")
    liu = build_model(load_config("system=cartpole", "bound=liu_certified", *fast))
    tube = build_model(load_config("system=cartpole", "bound=shaped_certified", *fast))
    assert tube.metric is not None and liu.metric is not None
    assert tube.L == liu.L < 1.0 and np.array_equal(tube.metric.M, liu.metric.M)
    assert tube.tube.guaranteed and tube.tube.trajectory_level
    assert np.all(tube.tube.radii <= liu.tube.radii + 1e-12)
    assert tube.tube.radii[-1] < 0.9 * liu.tube.radii[-1]
    rows = compare(load_config("system=cartpole", "bound=shaped_certified",
                               "experiment=tubes", *fast)).summary.set_index("bound")
    assert rows.loc["shaped_certified", "coverage_verdict"] == "consistent"
    assert rows.loc["shaped_certified", "r_T"] > rows.loc["empirical", "r_T"]
