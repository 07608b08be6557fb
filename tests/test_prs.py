"""The peers' reachable sets (prs, prs_union): exact covariances, coverage at the level they
claim, refused or unguaranteed where their assumptions fail."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import prs
from pipeline.assemble import build_model
from pipeline.errors import ParameterError
from pipeline.sim.statistics import clopper_pearson

A = np.array([[1.0, 0.1], [0.35462 - 1.3058, 0.85 - 0.9451]])  # ampyc's A + BK
W = 5e-4 * np.eye(2)


def simulated_errors(T: int, samples: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = np.zeros((samples, T + 1, 2))
    for t in range(T):
        e[:, t + 1] = e[:, t] @ A.T + rng.normal(0.0, np.sqrt(5e-4), (samples, 2))
    return e


def test_the_covariances_are_the_errors_covariances():
    e = simulated_errors(10, 200_000)
    sigma = prs.covariances(A, W, 10)
    for t in (1, 5, 10):
        assert np.allclose(np.cov(e[:, t].T), sigma[t], rtol=0.0, atol=0.02 * sigma[t].max())
    stationary = prs.stationary_covariance(A, W)
    assert np.allclose(A @ stationary @ A.T + W, stationary)
    # Σ_∞⁻¹ makes A a contraction: ‖Σ_∞^{-½} A Σ_∞^{½}‖ <= 1
    w, v = np.linalg.eigh(stationary)
    root = (v * np.sqrt(w)) @ v.T
    assert np.linalg.norm(np.linalg.inv(root) @ A @ root, ord=2) <= 1.0


@pytest.mark.parametrize("union", [False, True])
def test_the_sets_hold_at_the_level_they_claim(union):
    T, delta, samples = 40, 0.05, 40_000
    tube = prs.prs_tube(A, W, T, delta, union=union, exact=True)
    e = simulated_errors(T, samples, seed=1)
    norms = np.sqrt(np.einsum("bti,ij,btj->bt", e, tube.weight, e))
    inside = norms <= tube.radii + 1e-12
    if union:
        count = int(inside.all(axis=1).sum())
    else:
        count = int(inside.sum(axis=0)[1:].min())  # the worst single t
    low, high = clopper_pearson(count, samples)
    assert high >= 1.0 - delta
    # and not loose: the per-time set is nearly exact at stationarity
    if not union:
        assert low <= 1.0 - delta + 0.01


def test_an_unstable_error_is_refused():
    with pytest.raises(ParameterError, match="spectral radius"):
        prs.prs_tube(np.array([[1.01]]), np.eye(1), 10, 0.1, union=True, exact=True)


def test_prs_is_guaranteed_only_for_linear_gaussian_systems(load_config):
    linear = build_model(load_config("system=ampyc_segway", "bound=prs_union"))
    assert linear.tube.guaranteed and linear.tube.trajectory_level
    assert linear.tube.weight is not None and linear.L <= 1.0
    uniform = build_model(load_config("system=ampyc_segway", "bound=prs", "noise=uniform"))
    assert not uniform.tube.guaranteed and not uniform.tube.trajectory_level
    nonlinear = build_model(load_config("system=drag_hovercraft", "bound=prs_union"))
    assert not nonlinear.tube.guaranteed
    assert "not affine" in nonlinear.lipschitz_source


def test_noise_variance_takes_a_covariance_matrix(load_config):
    """noise.variance as a matrix reaches the noise model and the reachable sets; a bad one
    is refused in one line naming the field."""
    model = build_model(load_config("system=ampyc_segway", "bound=prs_union",
                                    "noise.variance=[[5e-4,1e-4],[1e-4,5e-4]]"))
    assert np.allclose(model.noise.cov, [[5e-4, 1e-4], [1e-4, 5e-4]])
    assert model.noise.sigma == pytest.approx(np.sqrt(6e-4))
    isotropic = build_model(load_config("system=ampyc_segway", "bound=prs_union"))
    assert model.tube.max_radius != isotropic.tube.max_radius
    for bad in ("[[5e-4,1e-4],[1e-4]]", "[[1,2],[3,4]]", "[[1,0],[0,-1]]"):
        with pytest.raises(ParameterError, match=r"^noise\.variance") as error:
            build_model(load_config("system=ampyc_segway", f"noise.variance={bad}"))
        assert "\n" not in str(error.value)


BOX_ROWS = np.vstack([np.eye(2), -np.eye(2)])


def test_the_rows_union_holds_for_all_rows_and_t_and_is_not_loose():
    """prs_union's rows: true: every row of the box at every t inside its depth with
    probability >= 1 - δ, and 0.85 times those depths exceeded more often than δ (the test
    of power: a depth that is far too deep would pass the first check)."""
    T, delta, samples = 40, 0.05, 40_000
    depths = prs.RowUnion(A, W, T, delta).depths(BOX_ROWS)
    e = simulated_errors(T, samples, seed=2)
    projected = e @ BOX_ROWS.T
    inside = (projected <= depths[None] + 1e-12).all(axis=(1, 2))
    assert clopper_pearson(int(inside.sum()), samples)[1] >= 1.0 - delta
    shallow = (projected <= 0.85 * depths[None]).all(axis=(1, 2))
    assert clopper_pearson(int(shallow.sum()), samples)[1] < 1.0 - delta
    # an input row takes no share of δ and gets no depth
    with_input = prs.RowUnion(A, W, T, delta).depths(np.vstack([BOX_ROWS, np.zeros((1, 2))]))
    assert np.array_equal(with_input[:, :4], depths) and not with_input[:, 4].any()


def test_the_rows_union_is_within_1_2_of_the_exact_joint_quantile(load_config):
    """On ampyc's segway at δ = 0.1 (where the ellipsoid's union bound is 1.23 times the
    exact one-box quantile): the rows' depths through the config path are at most 1.2 times
    the exact quantile of the largest box excursion, and never below it."""
    T, delta = 40, 0.1
    model = build_model(load_config("system=ampyc_segway", "bound=prs_union",
                                    f"delta={delta}", "bound.rows=true"))
    plain = build_model(load_config("system=ampyc_segway", "bound=prs_union",
                                    f"delta={delta}"))
    bounds_ = np.radians([30.0, 45.0, 30.0, 45.0])
    deep = (bounds_ - model.erosion.tighten(BOX_ROWS, bounds_)).max(axis=0)[:2]
    ellipsoid = (bounds_ - plain.erosion.tighten(BOX_ROWS, bounds_)).max(axis=0)[:2]
    assert np.all(deep < ellipsoid)
    e = simulated_errors(T, 100_000, seed=3)
    shape = np.sqrt(np.diag(prs.stationary_covariance(A, W)))
    exact = np.quantile((np.abs(e) / shape).max(axis=(1, 2)), 1.0 - delta) * shape
    assert np.all(deep >= exact) and np.all(deep <= 1.2 * exact), deep / exact


def test_the_rows_union_is_refused_where_it_would_not_hold(load_config):
    with pytest.raises(ParameterError, match=r"^bound\.rows"):
        load_config("system=ampyc_segway", "bound=prs", "+bound.rows=true")
    with pytest.raises(ParameterError, match=r"^bound\.rows"):
        load_config("system=ampyc_segway", "bound=prs_union", "bound.rows=5")
    with pytest.raises(ParameterError, match=r"^bound\.rows.*obstacles"):
        load_config("scenario=unicycle_gap", "bound=prs_union", "bound.rows=true")


def test_the_mpc_keeps_the_box_rows_by_their_union_depths(load_config):
    """scenario=ampyc_segway_smpc with prs_union's rows: the MPC's tightened state box is
    the rows' union depths, a verified plan exists at t = 0 and no constraint is left."""
    from pipeline.mpc.scp import tightened_path_constraints
    from pipeline.tasks.closed_loop import run_closed_loop

    cfg = load_config("scenario=ampyc_segway_smpc", "bound=prs_union", "bound.rows=true",
                      "delta=0.01", "scenario.start=[0.2,0.3]", "sim.n_trajectories=4",
                      "sim.workers=1")
    model = build_model(cfg)
    path, tightened = tightened_path_constraints(model.system, model.erosion)
    assert path is not None and tightened is not None
    union = prs.RowUnion(model.system.jac_x(np.zeros(2), np.zeros(1)), 5e-4 * np.eye(2),
                         cfg.T, cfg.delta)
    assert np.allclose(path.g[None] - tightened, union.depths(path.G))
    row = run_closed_loop(cfg, {}).summary.row()
    assert row["feasible"] and row["path_safety_rate"] == 1.0, row


def test_the_rows_variance_survives_a_non_normal_error_and_tiny_rows():
    """A non-normal A (eigenvalues 0.5, 0.5; entries 1.5e5) makes Σ_t's entries huge while
    the variance along (1, -1) stays small: read off Σ_t in floating point it cancels to 0
    (a depth of 0: exceeded almost surely); propagated along the row it equals the variance
    computed in 80 digits (mpmath). A row of length 1e-170 gets its depth scaled, not an
    underflowed 0."""
    import mpmath

    A_bad = np.array([[-149999.5, 150000.0], [-150000.0, 150000.5]])
    row = np.array([[1.0, -1.0]]) / np.sqrt(2.0)
    union = prs.RowUnion(A_bad, np.eye(2), 10, 0.05)
    with mpmath.workdps(80):
        a, M, variance = mpmath.matrix(row.tolist()), mpmath.matrix(A_bad.tolist()), 0
        for _ in range(10):
            variance += (a * a.T)[0]
            a = a * M
    exact = float(mpmath.sqrt(variance))
    # floating point still rounds the propagated row (the nilpotent part amplifies a 1e-16
    # error by k·1.5e5): about 1e-6 relative here, against a variance cancelled to 0
    assert union.standard_deviations(row)[-1, 0] == pytest.approx(exact, rel=1e-5)
    assert union.depths(row)[-1, 0] == pytest.approx(union.multiplier(1) * exact, rel=1e-5)
    cancelled = np.sqrt(max(float((row @ prs.covariances(A_bad, np.eye(2), 10)[-1] @ row.T)[0, 0]),
                            0.0))
    assert abs(cancelled - exact) > 0.5 * exact  # what reading it off Σ_t gave
    tiny = prs.RowUnion(A, W, 5, 0.05)
    assert tiny.depths(np.array([[1e-170, 0.0]]))[-1, 0] == pytest.approx(
        1e-170 * tiny.depths(np.array([[1.0, 0.0]]))[-1, 0], rel=1e-12)
    for bad in (0.0, 1.0):
        with pytest.raises(ParameterError, match=r"^delta"):
            prs.RowUnion(A, W, 5, bad)
    with pytest.raises(ParameterError, match=r"^rows"):
        tiny.depths(np.ones((2, 3)))


def test_a_system_affine_only_where_sampled_is_not_labelled_exact(load_config):
    """The reachable sets carry no region: a saturated system sampled only inside its
    linear zone is not called exact (its tube is labelled not guaranteed), while a declared
    linear system is proved affine on its tape."""
    small = ("system=saturated_double_integrator", "bound=prs_union",
             "system.lipschitz_region.low=[-0.05,-0.05]",
             "system.lipschitz_region.high=[0.05,0.05]")
    model = build_model(load_config(*small))
    assert not model.tube.guaranteed and "only at sampled states" in model.lipschitz_source
    assert build_model(load_config("system=ampyc_segway", "bound=prs_union")).tube.guaranteed
