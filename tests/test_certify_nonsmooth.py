"""The certificate on dynamics that are only piecewise smooth (saturation, dead zones, abs,
fmin/fmax), that jump (floor, conditions, wrap), or that are undefined somewhere (powers):
each class either certified at or above its true supremum, or refused in one line naming
the declared expression.

True values are computed independently: by central differences of ``step`` (never the tape
the certificate encloses), or by hand where the pieces are known.
"""

from __future__ import annotations

import time

import mpmath
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.certify import CertificateSettings, certified_region, certify_system, intervals
from pipeline.compose import CONF_DIR
from pipeline.errors import ParameterError
from pipeline.systems import DeclaredSystem
from pipeline.systems.tape import dependence


def system_of(*expressions: str, u_low=(-0.1,), u_high=(0.1,)) -> DeclaredSystem:
    states = [f"x{i + 1}" for i in range(len(expressions))]
    inputs = [f"u{i + 1}" for i in range(len(u_low))]
    return DeclaredSystem({"name": "case", "states": states, "inputs": inputs,
                           "input_box": {"low": list(u_low), "high": list(u_high)},
                           "goal": [0.0] * len(states),
                           "next": dict(zip(states, expressions, strict=True))})


def sampled_norm(system: DeclaredSystem, low, high, samples: int = 60_000, seed: int = 0,
                 h: float = 1e-7) -> float:
    """max ‖J‖₂ over random points of box × U, J by central differences of ``step``."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(low, high, (samples, system.n))
    u = rng.uniform(system.u_low, system.u_high, (samples, system.p))
    columns = [(system.step(x + h * e, u) - system.step(x - h * e, u)) / (2 * h)
               for e in np.eye(system.n)]
    return float(np.linalg.norm(np.stack(columns, axis=-1), ord=2, axis=(-2, -1)).max())


BOX2 = ([-1.0, -1.0], [1.0, 1.0])


# --- the reported counter-examples, each class at its root ----------------------------------------

@pytest.mark.parametrize(("expressions", "true"), [
    # a saturation inside the box: its plateau is not at a vertex
    (("x1 + 0.1*clip(2*x1 + u1, -1, 1)", "x2"), 1.2),
    # a dead zone made of two kinks
    (("abs(x1) - abs(x1 - 0.2) + u1", "x2"), 2.0),
    # fmin and fmax of the same pair: the Jacobian is a permutation, norm 1
    (("fmin(x1, x2) + u1", "fmax(x1, x2)"), 1.0),
])
def test_a_piecewise_affine_jacobian_is_certified_at_its_supremum(expressions, true):
    system = system_of(*expressions)
    certificate = certify_system(system, *BOX2, field="box")
    assert certificate.converged
    assert true - 1e-9 <= certificate.L <= true + 1e-6, certificate.summary()
    assert certificate.L >= sampled_norm(system, *BOX2) - 1e-6


@pytest.mark.parametrize("coordinate", ["x1", "u1"])
def test_a_coordinate_reaching_the_jacobian_through_a_switch_is_not_affine(coordinate):
    """CasADi differentiates comparisons to 0, so ∂J/∂x1 of a clip does not involve x1: the
    old structural test called it affine and looked at the vertices only."""
    tapes = system_of("x1 + 0.1*clip(2*x1 + u1, -1, 1)", "x2").jacobian_tapes()
    kinds = dict(zip(tapes.names, tapes.dependence, strict=True))
    assert kinds[coordinate] == "general" and kinds["x2"] == "none"
    for text in ("x1 * sign(x2)", "x1 * abs(x2)", "x1 * fmax(x2, 0)", "x1 * floor(x2)",
                 "x1 * (2 if x2 > 0 else 1)", "x1 * if_else(x2, 2, 1)",
                 "x1 * ((x2 > 0) and (x2 < 1))", "x1 * (not x2)"):
        tape = system_of(text, "x2").jacobian_tapes().jacobian
        assert dependence(tape)[1] == "general", text


def test_affine_coordinates_are_still_enumerated_at_vertices():
    # thrust * sin(theta): affine in the thrust, general in theta
    tapes = system_of("x1 + 0.1 * u1 * sin(x2)", "x2").jacobian_tapes()
    assert tapes.dependence == ("none", "general", "affine")


def test_a_condition_that_is_not_a_comparison_is_a_jump():
    """if_else of a non-comparison jumps where its condition crosses 0."""
    with pytest.raises(ParameterError) as error:
        certify_system(system_of("x1*if_else(fmax(0.5 - abs(x2), 0), 2, 0.5) + u1", "x2"),
                       *BOX2, field="box")
    message = str(error.value)
    assert "\n" not in message and "system.next.x1: an if_else" in message
    for text in ("x1 + 0.1 * (not x2)", "x1 + 0.1 * (x2 and x1)", "x1 + 0.1 * (x2 or 0)",
                 "x1 + (0.1 if x2 else 0.2)"):
        with pytest.raises(ParameterError, match=r"system\.next\.x1: .* may switch"):
            certify_system(system_of(text, "x2"), *BOX2, field="box")
    # decided on the box (the condition never 0 there): certified
    decided = system_of("x1*if_else(fmax(0.5 - abs(x2), 0), 2, 0.5) + u1", "x2")
    assert certify_system(decided, [-1.0, -0.4], [1.0, 0.4], field="box").L == \
        pytest.approx(2.0)


def test_a_state_the_jacobian_ignores_stays_boxed_where_f_jumps_outside_the_box():
    """wrap(θ) and floor(p/10) have a constant Jacobian and jump outside [-1, 1]: the region
    the tube carries keeps them boxed (the old region freed them)."""
    wrapped = system_of("x1 - 0.05*wrap(x1) + 0.1*u1")
    certificate = certify_system(wrapped, [-1.0], [1.0], field="box")
    assert certificate.L == pytest.approx(0.95)
    assert certificate.region_low.tolist() == [-1.0]
    assert certificate.region_high.tolist() == [1.0]
    assert [v.tolist() for v in certified_region(wrapped, [-1.0], [1.0])] == [[-1.0], [1.0]]
    # two states 2e-6 apart across π map 0.314 apart: no certificate may hold across it
    across = wrapped.step(np.array([[np.pi - 1e-6], [np.pi + 1e-6]]), np.zeros((2, 1)))
    assert abs(across[0, 0] - across[1, 0]) > 0.3
    # a state f is affine in, with no jump anywhere, is freed
    free = system_of("x1 + 0.1 * x2 + u1", "0.9 * x2")
    assert certify_system(free, [-1.0, -1.0], [1.0, 1.0], field="box").region_low[0] == -np.inf
    stairs = system_of("x1 + 0.1*floor(x1/10) + u1")
    with pytest.raises(ParameterError, match=r"system\.next\.x1: floor may switch"):
        certify_system(stairs, [-1.0], [1.0], field="box")
    # off the stairs' step: certified, boxed
    certificate = certify_system(stairs, [0.5], [5.0], field="box")
    assert certificate.L == pytest.approx(1.0) and certificate.region_high[0] == 5.0


def test_a_power_with_a_negative_base_is_refused_or_enclosed():
    """(u1 - 0.999)**u2 on u2 in [1.5, 2.5] is real only at u2 = 2: refused as undefined."""
    with pytest.raises(ParameterError, match=r"system\.next\.x1: a power may be undefined"):
        certify_system(system_of("0.5*x1*(u1 - 0.999)**u2", "x2", u_low=(-0.1, 1.5),
                                 u_high=(0.1, 2.5)), *BOX2, field="box")
    # the enclosure itself holds the integer powers of the negative base
    base = (np.array([-1.099]), np.array([-0.899]))
    lo, hi = intervals._power(base, (np.array([1.5]), np.array([2.5])))
    for b in (-1.099, -1.0, -0.899):
        assert lo[0] <= b**2 <= hi[0]
    lo, hi = intervals._power(base, (np.array([0.5]), np.array([3.5])))
    for b in (-1.099, -0.899):
        for k in (1, 2, 3):
            assert lo[0] <= b**k <= hi[0]
    # a positive base with an interval exponent: the usual exp(y log x)
    lo, hi = intervals._power((np.array([0.5]), np.array([2.0])), (np.array([1.5]),
                                                                  np.array([2.5])))
    assert lo[0] <= 0.5**2.5 and 2.0**2.5 <= hi[0]


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 2.0))
def test_the_power_enclosure_holds_every_real_value(base, base_width, exponent, width):
    """Against mpmath at 60 digits: every real x**y on the box lies in the enclosure."""
    lo, hi = intervals._power((np.array([base]), np.array([base + base_width])),
                              (np.array([exponent]), np.array([exponent + width])))
    mpmath.mp.dps = 60
    xs = np.linspace(base, base + base_width, 9)
    ys = np.concatenate([np.linspace(exponent, exponent + width, 9),
                         np.arange(np.ceil(exponent), np.floor(exponent + width) + 1)])
    for x in xs:
        for y in ys:
            if x == 0.0 and y <= 0.0:
                continue
            if x < 0.0 and y != np.floor(y):
                # not real: a float is a dyadic rational, so a non-integer one has an even
                # denominator (an imaginary-part test let (-0.5)**1e-38 through as 1)
                continue
            real = mpmath.re(mpmath.power(mpmath.mpf(float(x)), mpmath.mpf(float(y))))
            assert mpmath.mpf(lo[0]) <= real <= mpmath.mpf(hi[0]), (x, y, lo, hi)


def test_infinite_ends_stay_infinite_and_never_nan():
    exp, log = intervals._UNARY["EXP"], intervals._UNARY["LOG"]
    lo, hi = exp((np.array([710.0]), np.array([711.0])))
    assert not np.isnan(lo).any() and hi[0] == np.inf
    assert mpmath.mpf(lo[0]) <= mpmath.exp(710)  # sound: e^710 exceeds every double
    lo, hi = log((np.array([0.0]), np.array([0.0])))
    assert lo[0] == -np.inf and not np.isnan(hi).any()
    lo, hi = exp((np.array([-np.inf]), np.array([np.inf])))
    assert lo[0] <= 0.0 and hi[0] == np.inf


# --- pieces ---------------------------------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(st.floats(-1.0, 0.9), st.floats(0.01, 1.0), st.floats(-1.0, 0.9), st.floats(0.01, 1.0))
def test_the_pieces_cover_the_jacobian_at_every_point(x1, w1, x2, w2):
    """Every J(z) at a point of the box lies in one of the box's pieces."""
    system = system_of("x1 + 0.1*clip(2*x1 + u1 - x2, -0.5, 0.5) + abs(x1 - x2) * 0.2",
                       "fmin(x1, 0.5 * x2) + fmax(x2, 0.3)")
    lo = np.array([x1, x2, -0.1])
    hi = np.array([min(x1 + w1, 1.0), min(x2 + w2, 1.0), 0.1])
    pieces_lo, pieces_hi, owner = intervals.enclose_pieces(
        system.jacobian_tapes().jacobian, lo[None], hi[None])
    assert set(owner.tolist()) == {0}
    z = np.random.default_rng(3).uniform(lo, hi, (3000, 3))
    J = system.jac_x(z[:, :2], z[:, 2:]).transpose(0, 2, 1).reshape(-1, 4)
    inside = ((J[:, None] >= pieces_lo[None]) & (J[:, None] <= pieces_hi[None])).all(axis=2)
    assert inside.any(axis=1).all()


def test_a_smooth_tape_is_one_piece_equal_to_its_enclosure():
    tape = system_of("x1 + 0.1 * sin(x2) * u1", "0.9 * x2 + 0.1 * x1**2").jacobian_tapes()
    lo, hi = np.array([[-1.0, -1.0, -0.1]]), np.array([[1.0, 1.0, 0.1]])
    pieces_lo, pieces_hi, owner = intervals.enclose_pieces(tape.jacobian, lo, hi)
    plain_lo, plain_hi, _ = intervals.enclose(tape.jacobian, lo, hi)
    assert owner.tolist() == [0]
    assert np.array_equal(pieces_lo, plain_lo) and np.array_equal(pieces_hi, plain_hi)


# --- the saturated double integrator ----------------------------------------------------------

def test_the_saturated_double_integrator_is_certified_at_its_supremum():
    """Both integrators: within 1e-6 of the sampled maximum (the issue asks 1 %), in seconds
    (the issue allows a minute), through the config path."""
    raw = yaml.safe_load((CONF_DIR / "system" / "saturated_double_integrator.yaml").read_text())
    low, high = raw["lipschitz_region"]["low"], raw["lipschitz_region"]["high"]
    for integrator in ("euler", "rk4"):
        system = DeclaredSystem({**raw, "integrator": integrator})
        start = time.perf_counter()
        certificate = certify_system(system, low, high, field="box",
                                     settings=CertificateSettings(tol=1e-7))
        assert time.perf_counter() - start < 60.0
        sampled = sampled_norm(system, low, high, samples=100_000)
        assert sampled - 1e-7 <= certificate.L <= sampled * (1 + 1e-6), (
            integrator, certificate.summary(), sampled)
        # both pieces are in the box: the saturated and the linear closed loop
        assert certificate.L > 1.0


def test_the_config_path_certifies_the_saturated_double_integrator(load_config):
    from pipeline import assemble

    cfg = load_config("system=saturated_double_integrator")
    model = assemble.build_model(cfg)
    assert model.tube.params["certified"] and model.lipschitz_source.startswith("certified")
    system = model.system
    sampled = sampled_norm(system, cfg.system.lipschitz_low, cfg.system.lipschitz_high)
    assert sampled - 1e-7 <= model.L <= sampled + 1e-3
