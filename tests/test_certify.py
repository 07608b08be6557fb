"""The certified contraction bound (pipeline/certify): sound, tight where it should be, refusing
what it cannot prove.

Soundness is checked against finite differences of f (never the symbolic Jacobian the
certificate encloses) at 10⁵ random points of the box, and the check is shown to catch a
certificate that skips a sub-box or uses a wrong interval extension.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import certify
from pipeline.certify import CertificateError, CertificateSettings, certify_system, intervals
from pipeline.certify import contraction as contraction_module
from pipeline.compose import CONF_DIR
from pipeline.errors import ParameterError
from pipeline.systems import DeclaredSystem, PlanarQuadrotor, Unicycle

QUADROTOR_BOX = ([-np.inf, -np.inf, -0.3, -0.5, -2.0, -2.0],
                 [np.inf, np.inf, 0.3, 2.0, 0.5, 2.0])


def declared(name: str) -> DeclaredSystem:
    return DeclaredSystem(yaml.safe_load((CONF_DIR / "system" / f"{name}.yaml").read_text()))


#: every function of the whitelist that has a derivative, on a box where all are defined
MIXED = {
    "name": "mixed", "states": ["a", "b", "c"], "inputs": ["u"], "u_max": 0.5,
    "goal": [1.0, 1.0, 1.0], "eta": 0.1, "integrator": "euler",
    "rate": {
        "a": "sin(b) * cos(c) + tan(0.3 * a) - exp(-a) * u + hypot(a, b) / (1 + c**2)",
        "b": "log(1 + a) - sqrt(b) + atan2(b, a) + tanh(c - u) + abs(a - b) * 0.1",
        "c": "sinh(0.2 * a) - cosh(0.3 * b) + fmin(a, c) - fmax(b, u) + asin(0.3 * c) "
             "+ acos(0.2 * a) + atan(b) + a**2.5 * 0.05 + clip(c, 0.8, 1.4)",
    },
}
MIXED_BOX = ([0.5, 0.5, 0.5], [1.5, 1.5, 1.5])

@functools.cache
def mixed() -> DeclaredSystem:
    return DeclaredSystem(MIXED)


#: ∂f/∂θ = 1 + 0.5 cos(θ - 0.3): its supremum 1.5 lies inside the box, at θ = 0.3
PEAK = {"name": "peak", "states": ["theta"], "inputs": ["u"], "u_max": 0.1, "goal": [0.3],
        "next": {"theta": "theta + 0.5 * sin(theta - 0.3) + u"}}
PEAK_BOX = ([-1.0], [1.0])


@functools.lru_cache(maxsize=8)
def _finite_difference_jacobians(system, low, high, samples, seed):
    """J by central differences of f at random points of box × U (cached per box)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(low), np.asarray(low), -1.0)
    hi = np.where(np.isfinite(high), np.asarray(high), 1.0)
    x = rng.uniform(lo, hi, (samples, system.n))
    u = rng.uniform(system.u_low, system.u_high, (samples, system.p))
    h = 1e-6
    columns = []
    for j in range(system.n):
        step = np.zeros(system.n)
        step[j] = h
        columns.append((system.successor(x + step, u) - system.successor(x - step, u)) / (2 * h))
    return np.stack(columns, axis=-1)


def finite_difference_maximum(system, low, high, factor=None, samples=100_000, seed=0,
                              rows=None):
    """max ‖S J S⁻¹‖₂ over random points of box × U, J by central differences of f."""
    J = _finite_difference_jacobians(system, tuple(np.asarray(low, float)),
                                     tuple(np.asarray(high, float)), samples, seed)
    if rows is not None:
        J = J[:, rows][:, :, rows]
    S = np.eye(J.shape[-1]) if factor is None else factor
    return float(np.linalg.norm(S @ J @ np.linalg.inv(S), ord=2, axis=(-2, -1)).max())


def assert_holds(system, low, high, certificate, factor=None, rows=None):
    sampled = finite_difference_maximum(system, low, high, factor, rows=rows)
    # central differences with h = 1e-6 are exact to about 1e-9 here
    assert certificate.L >= sampled - 1e-8, (certificate.L, sampled)


@pytest.fixture(scope="module")
def quadrotor() -> DeclaredSystem:
    return declared("quadrotor_declared")


def riccati_root(system) -> np.ndarray:
    # a fixed, well-conditioned metric: the LQR's Riccati matrix, scaled to λ_min = 1
    P = system.riccati / np.linalg.eigvalsh(system.riccati).min()
    w, v = np.linalg.eigh(P)
    return (v * np.sqrt(w)) @ v.T


# --- interval enclosures ---------------------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.5, 1.5), min_size=4, max_size=4),
       st.lists(st.floats(0.0, 0.5), min_size=4, max_size=4))
def test_the_enclosure_holds_the_jacobian_at_every_point_of_a_box(centre, half):
    system = mixed()
    lo = np.clip(np.array(centre) - half, [0.5, 0.5, 0.5, -0.5], [1.5, 1.5, 1.5, 0.5])
    hi = np.clip(np.array(centre) + half, lo, [1.5, 1.5, 1.5, 0.5])
    j_lo, j_hi, _ = intervals.enclose(system.jacobian_tapes().jacobian, lo[None], hi[None])
    points = np.random.default_rng(1).uniform(lo, hi, (2000, 4))
    jac = system.jac_x(points[:, :3], points[:, 3:]).transpose(0, 2, 1).reshape(2000, -1)
    assert np.all(np.isfinite(j_lo)) and np.all(np.isfinite(j_hi))
    assert np.all(jac >= j_lo) and np.all(jac <= j_hi)


def test_outward_rounding_moves_every_end_outward():
    one = np.array([1.0])
    lo, hi = intervals.enclose(DeclaredSystem(PEAK).jacobian_tapes().jacobian,
                               np.array([[0.3, 0.0]]), np.array([[0.3, 0.0]]))[:2]
    # a point: the exact value 1.5 strictly inside the rounded-out interval
    assert lo[0, 0] < 1.5 < hi[0, 0] and hi[0, 0] - lo[0, 0] < 1e-13
    assert intervals._rounded(one, one)[0][0] < 1.0 < intervals._rounded(one, one)[1][0]


# --- soundness against finite differences ----------------------------------------------------

@pytest.mark.slow
def test_the_quadrotor_certificate_is_above_every_sample(quadrotor):
    low, high = QUADROTOR_BOX
    S = riccati_root(quadrotor)
    for factor in (None, S):
        certificate = certify_system(quadrotor, low, high, field="box", factor=factor,
                                     settings=CertificateSettings(tol=1e-6))
        assert certificate.converged and certificate.L >= certificate.sampled
        assert_holds(quadrotor, low, high, certificate, factor)


@pytest.mark.slow
def test_a_system_without_structure_is_certified_above_every_sample():
    """Four coordinates to branch on: the budget is spent with a gap (reported), and the
    bound still holds."""
    system = mixed()
    certificate = certify_system(system, *MIXED_BOX, field="box",
                                 settings=CertificateSettings(tol=1e-4, budget=20_000))
    assert certificate.branched == ("a", "b", "c", "u") and certificate.vertices == 1
    assert certificate.boxes <= 20_000 and 0 < certificate.gap < 0.2
    assert "budget spent, gap" in certificate.summary()
    assert_holds(system, *MIXED_BOX, certificate)


@pytest.mark.slow
def test_the_hovercraft_certificate_is_above_every_sample():
    system = declared("drag_hovercraft")
    low = [-0.5, -0.5, -1.5, -1.5]
    high = [3.0, 4.0, 1.5, 1.5]
    certificate = certify_system(system, low, high, field="box")
    assert certificate.branched == ("v_x", "v_y") and certificate.vertices == 1
    assert_holds(system, np.array(low), np.array(high), certificate)


def test_the_generic_certificate_matches_the_hand_derived_one(quadrotor):
    """Same box, same metric: the hand grid's sampled maximum <= generic <= hand bound."""
    hand = PlanarQuadrotor(lqr_q=(2.25, 2.25, 1, 1, 1, 1))
    M = hand.riccati / np.linalg.eigvalsh(hand.riccati).min()
    low = [None if not np.isfinite(v) else v for v in QUADROTOR_BOX[0]]
    high = [None if not np.isfinite(v) else v for v in QUADROTOR_BOX[1]]
    by_hand = hand.certify_contraction(M, low, high, 1e-3)
    generic = certify_system(quadrotor, *QUADROTOR_BOX, field="box", factor=riccati_root(hand),
                             settings=CertificateSettings(tol=1e-7))
    assert by_hand["grid_max"] - 1e-12 <= generic.L <= by_hand["L"]
    assert abs(generic.L - by_hand["L"]) <= 1e-4


@pytest.mark.slow
def test_the_lookahead_q_part_is_exactly_one_minus_eta_k():
    """The declared look-ahead unicycle (the class's steps, to the last bit), on a box where
    the inversion is always solvable (|u| <= 1, |q| <= 0.5): its certified q-block of ∂f/∂x
    is 1 - ηk."""
    raw = yaml.safe_load((CONF_DIR / "system" / "unicycle_lookahead_declared.yaml").read_text())
    system = DeclaredSystem({**raw, "u_max": 1.0})
    low, high = [-0.5, -0.5, -np.pi], [0.5, 0.5, np.pi]
    certificate = certify_system(system, low, high, field="box", rows=[0, 1],
                                 settings=CertificateSettings(tol=1e-10))
    assert abs(certificate.L - (1 - 0.1 * 0.4)) <= 1e-9
    assert_holds(system, low, high, certificate, rows=[0, 1])


SHRINK_TOL = 1e-6


@pytest.fixture(scope="module")
def whole(quadrotor):
    return certify_system(quadrotor, *QUADROTOR_BOX, field="box",
                          settings=CertificateSettings(tol=SHRINK_TOL))


@pytest.mark.slow
@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 0.29), st.floats(0.0, 0.29), st.floats(0.0, 1.4), st.floats(0.0, 1.4))
def test_shrinking_the_box_never_raises_the_bound(quadrotor, whole, cut_low, cut_high, v_low,
                                                  v_high):
    tol = SHRINK_TOL
    low, high = (np.array(side) for side in QUADROTOR_BOX)
    inner_low, inner_high = low.copy(), high.copy()
    inner_low[2] += cut_low
    inner_high[2] -= cut_high
    inner_low[3] = -0.5 + v_low * (2.5 - 0.1) / 1.4 * 0.5
    inner_high[3] = 2.0 - v_high * (2.5 - 0.1) / 1.4 * 0.5
    inner = certify_system(quadrotor, inner_low, inner_high, field="box",
                           settings=CertificateSettings(tol=tol))
    # each is within tol of its own supremum, and the inner supremum is at most the outer one
    assert inner.L <= whole.L + tol


# --- a wrong certificate is caught -----------------------------------------------------------

def test_the_sample_check_catches_a_skipped_sub_box(monkeypatch):
    system = DeclaredSystem(PEAK)
    honest = certify_system(system, *PEAK_BOX, field="box", settings=CertificateSettings(1e-6))
    assert_holds(system, *PEAK_BOX, honest)
    bounds = contraction_module._Problem.bounds

    def skipping(self, box_lo, box_hi):
        # drop the small sub-boxes around the supremum, their sampled centres with them
        upper, sampled, hints = bounds(self, box_lo, box_hi)
        skipped = (box_lo[:, 0] <= 0.3) & (box_hi[:, 0] >= 0.3) & (box_hi[:, 0] - box_lo[:, 0]
                                                                    < 0.1)
        return (np.where(skipped[:, None], -np.inf, upper), np.where(skipped, -np.inf, sampled),
                hints)

    monkeypatch.setattr(contraction_module._Problem, "bounds", skipping)
    wrong = certify_system(system, *PEAK_BOX, field="box", settings=CertificateSettings(1e-6))
    assert wrong.L < honest.L
    with pytest.raises(AssertionError):
        assert_holds(system, *PEAK_BOX, wrong)


def test_a_wrong_interval_extension_is_caught(monkeypatch):
    """cos enclosed by its ends only (the peak inside missed): refused by the certificate's
    own consistency check, or else by the sample check."""
    def ends_only(a):
        values = np.cos(a[0]), np.cos(a[1])
        return np.minimum(*values), np.maximum(*values)

    monkeypatch.setitem(intervals._UNARY, "COS", ends_only)
    system = DeclaredSystem(PEAK)
    with pytest.raises((AssertionError, CertificateError, ParameterError)):
        certificate = certify.certify(system.jacobian_tapes(), *PEAK_BOX, system.u_low,
                                      system.u_high, tol=1e-6)
        assert_holds(system, *PEAK_BOX, certificate)


# --- refusals --------------------------------------------------------------------------------

def test_what_cannot_be_certified_is_refused_in_one_line(quadrotor):
    low, high = QUADROTOR_BOX
    unbounded = list(high)
    unbounded[2] = np.inf
    with pytest.raises(ParameterError, match="theta is unbounded in the box") as error:
        certify_system(quadrotor, low, unbounded, field="bound.box")
    assert "\n" not in str(error.value) and str(error.value).startswith("bound.box = ")
    jumping = DeclaredSystem({"name": "stairs", "states": ["x"], "inputs": ["u"],
                              "u_max": 0.1, "goal": [0.0],
                              "next": {"x": "0.5 * x + 0.1 * floor(4 * x) + u"}})
    with pytest.raises(ParameterError, match=r"f may jump or be undefined there.*"
                                             r"system.next.x: floor may switch"):
        certify_system(jumping, [-1.0], [1.0], field="box")
    # off the jumps the same system is certified: 0.5
    assert certify_system(jumping, [0.01], [0.24], field="box").L == pytest.approx(0.5)
    with pytest.raises(ParameterError, match=r"a declared system .* unicycle is a hand-written"):
        certify_system(Unicycle(), [0, 0, 0], [1, 1, 1], field="system.lipschitz_region")


@pytest.mark.slow
def test_lipschitz_certified_erodes_with_the_certified_constant(load_config):
    from pipeline import assemble

    cfg = load_config("system=quadrotor_declared", "lipschitz=certified", "T=50")
    model = assemble.build_model(cfg)
    low, high = cfg.system.lipschitz_low, cfg.system.lipschitz_high
    assert model.tube.params["certified"] and model.lipschitz_source.startswith("certified")
    assert model.L >= model.tube.params["certificate_sampled"]
    # the MPC is held to the box in the coordinates the Jacobian depends on, not the positions
    region_low, region_high = model.tube.region
    assert np.all(np.isinf(region_low[:2])) and np.array_equal(region_low[2:], low[2:])
    assert np.array_equal(region_high[2:], high[2:])
    assert_holds(model.system, np.array(low), np.array(high),
                 certify_system(model.system, low, high, field="box"))
    with pytest.raises(ParameterError, match="hand-written class"):
        assemble.build_model(load_config("system=unicycle", "lipschitz=certified"))


@pytest.mark.slow
def test_a_certified_closed_loop_keeps_the_box_and_its_tube():
    """The drag hovercraft (its Jacobian not affine in anything): L certified on its region,
    the MPC keeps the nominal's velocities in the region shrunk by the tube, and a Monte
    Carlo checks the tube's coverage at δ = 0.3, 0.1, 0.03."""
    from pipeline import config
    from pipeline.compose import compose_raw
    from pipeline.tasks.closed_loop import run_closed_loop

    run = run_closed_loop(config.parse(compose_raw(
        "scenario=drag_hovercraft_certified", "bound=liu", "lipschitz=certified",
        "sim.n_trajectories=40", "sim.workers=2")), {})
    row = run.summary.row()
    assert row["lipschitz_source"].startswith("certified") and row["L"] > 1.0
    assert row["feasible_every_step"] and row["fallback_count"] == 0
    # the actual velocities stayed in the certified box at every visited step
    assert row["region_max_excess"] < 0 and row["lipschitz_exceeded_fraction"] == 0.0
    assert row["safety_rate"] == 1.0
    checks = run.coverage.set_index("delta")
    assert {0.3, 0.1, 0.03} <= set(checks.index)
    assert (checks["verdict"] == "consistent").all()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(1, 5), condition=st.floats(1.0, 1e4),
       batch=st.integers(1, 40))
def test_the_interval_matrix_norm_holds_every_member_and_beats_the_norm_bound(
        seed, k, condition, batch):
    """In a random metric: never below ‖S J S⁻¹‖ at a sampled member of the interval matrix or
    at a vertex of it, and never above the pure norm-bound term it refines."""
    from pipeline.certify.contraction import _Problem

    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    S = q @ np.diag(np.geomspace(1.0, np.sqrt(condition), k)) @ q.T
    S_inv = np.linalg.inv(S)
    problem = object.__new__(_Problem)  # only the factor is needed
    problem.S, problem.S_inv = S, S_inv
    problem.abs_S, problem.abs_S_inv = np.abs(S), np.abs(S_inv)
    mid = rng.standard_normal((batch, k, k))
    radius = np.abs(rng.standard_normal((batch, k, k))) * rng.uniform(0, 1, (batch, 1, 1))
    radius[rng.uniform(size=radius.shape) < 0.3] = 0.0
    bound, member = problem._interval_norm(mid, radius)
    # a member of each (to the rounding of mid + radius)
    assert np.all(np.abs(member - mid) <= radius + 1e-12 * (np.abs(mid) + radius))
    members = mid[:, None] + radius[:, None] * rng.uniform(-1, 1, (batch, 200, k, k))
    corners = mid[:, None] + radius[:, None] * rng.choice([-1.0, 1.0], (batch, 200, k, k))
    for sample in (members, corners):
        seen = np.linalg.norm(S @ sample @ S_inv, ord=2, axis=(-2, -1)).max(axis=1)
        assert np.all(bound >= seen * (1 - 1e-12)), (bound - seen).min()
    norm_bound = (np.linalg.norm(S @ mid @ S_inv, ord=2, axis=(-2, -1))
                  + np.linalg.norm(np.abs(S) @ radius @ np.abs(S_inv), ord=2, axis=(-2, -1)))
    assert np.all(bound <= norm_bound * (1 + 1e-12))


def test_an_unbounded_jacobian_is_named_with_its_entry_and_sub_box():
    """f = a + 0.1 |(a, b)| is continuous, but its Jacobian has no bound at the origin: the
    refusal names the entries and the sub-box that holds the pole."""
    system = DeclaredSystem({"name": "cone", "states": ["a", "b"], "inputs": ["u"],
                             "u_max": 0.1,
                             "next": {"a": "a + 0.1 * sqrt(a**2 + b**2)", "b": "0.9 * b + u"}})
    with pytest.raises(ParameterError) as info:
        certify_system(system, [-1, -1], [1, 1], field="system.lipschitz_region",
                       settings=CertificateSettings(budget=200))
    message = str(info.value)
    assert "∂a⁺/∂a, ∂a⁺/∂b on the sub-box a in [" in message, message
    assert "\n" not in message


#: ∂f/∂b = exp(b) spans 1e-304 to 1e304 on the box: in a metric of condition 1e6 the
#: interval matrix's bound overflows to inf
OVERFLOW = {"name": "overflow", "states": ["a", "b"], "inputs": ["u"], "u_max": 0.1,
            "goal": [0.0, 0.0], "next": {"a": "0.5 * a + exp(b) + u", "b": "0.5 * b"}}


def test_an_overflowing_bound_or_a_malformed_box_is_refused_in_one_line():
    system = DeclaredSystem(OVERFLOW)
    tapes = system.jacobian_tapes()
    # a bound that overflows in the metric's coordinates is refused, never an SVD error
    with pytest.raises(CertificateError, match=r"the bound overflows on part of the box .* "
                                               r"sub-box b in \[\d"):
        certify.certify(tapes, [-1.0, -700.0], [1.0, 700.0], [-0.1], [0.1],
                        factor=np.diag([1e6, 1.0]), budget=64)
    cases = [
        (([-1.0, 1.0], [1.0, -1.0]), r"low end is above its high end at state 1"),
        (([-1.0, np.nan], [1.0, 1.0]), r"NaN"),
        (([-1.0, -1e300], [1.0, 1e300]), r"at most 1e\+100 in magnitude"),
        (([-1.0], [1.0]), r"needs 2 state and 1 input bounds"),
    ]
    for (low, high), message in cases:
        with pytest.raises(CertificateError, match=message):
            certify.certify(tapes, low, high, [-0.1], [0.1])
    with pytest.raises(CertificateError, match="singular"):
        certify.certify(tapes, [-1.0, -1.0], [1.0, 1.0], [-0.1], [0.1],
                        factor=np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(CertificateError, match="finite 2 x 2 matrix"):
        certify.certify(tapes, [-1.0, -1.0], [1.0, 1.0], [-0.1], [0.1], factor=np.eye(3))
    with pytest.raises(CertificateError, match=r"rows must be state indices in \[0, 1\]"):
        certify.certify(tapes, [-1.0, -1.0], [1.0, 1.0], [-0.1], [0.1], rows=[0, 5])


@pytest.mark.slow
def test_the_12_state_quadrotor_is_bounded_above_every_sample_to_second_order():
    """A sub-box of the 3D quadrotor's region in its LQR's Riccati metric: the second-order
    bound holds above central differences at 20 000 points and is below the first-order one
    at the same budget."""
    system = declared("quadrotor3d")
    box = yaml.safe_load((CONF_DIR / "system" / "quadrotor3d.yaml").read_text())["lipschitz_region"]
    low = np.array(box["low"], float)
    high = np.array(box["high"], float)
    centre = (low + high) / 2
    low, high = centre + 0.25 * (low - centre), centre + 0.25 * (high - centre)
    S = riccati_root(system)
    first, second = (certify_system(system, low, high, field="box", factor=S,
                                    settings=CertificateSettings(budget=60, second_order=order))
                     for order in (False, True))
    sampled = finite_difference_maximum(system, low, high, S, samples=20_000)
    assert second.L >= sampled - 1e-8 and first.L >= sampled - 1e-8
    assert second.L < first.L
