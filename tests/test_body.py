"""A declared body the MPC keeps clear (pipeline/mpc/body.py, pipeline/certify/body.py): the
cart-pole's pole tip, ``p = (x + 2 l sin θ, 2 l cos θ)``, which is not two of the states.

The certified gain κ must bound how far the tip moves for every pair of states in the box, in
the tube's norm; the lifted obstacle rows must be the tip's rows linearised; and the closed
loop must keep the tip itself clear of a ledge, every applied plan verified there."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from pipeline.certify import CertificateError
from pipeline.certify.body import body_gain
from pipeline.compose import CONF_DIR
from pipeline.erosion import Erosion
from pipeline.errors import ParameterError
from pipeline.mpc.body import DeclaredBody, PlanarBody, body_of
from pipeline.systems import DeclaredSystem

TIP = ["x + 2 * half_length * sin(theta)", "2 * half_length * cos(theta)"]
BOX = (np.array([-1.2, -0.6, -0.15, -0.6]), np.array([0.2, 0.6, 0.15, 0.6]))


def cartpole(body=TIP) -> DeclaredSystem:
    declaration = yaml.safe_load((CONF_DIR / "system" / "cartpole.yaml").read_text())
    declaration["body"] = body
    return DeclaredSystem(declaration)


def tip(states: np.ndarray) -> np.ndarray:
    """The tip by hand (half-length 0.5), independent of the declaration's evaluation."""
    return np.stack([states[..., 0] + np.sin(states[..., 2]), np.cos(states[..., 2])], -1)


def random_metric(rng: np.random.Generator, n: int, condition: float) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(np.geomspace(1.0, condition, n)) @ Q.T


@pytest.mark.parametrize("seed", range(4))
def test_the_gain_bounds_how_far_the_tip_moves_between_any_two_states_of_the_box(seed):
    rng = np.random.default_rng(seed)
    system = cartpole()
    W = random_metric(rng, 4, [1.0, 10.0, 100.0, 1e3][seed])
    values, vectors = np.linalg.eigh(W)
    V = (vectors / np.sqrt(values)) @ vectors.T  # W^{-1/2}
    certificate = body_gain(system.body_tapes(), *BOX, V)
    assert certificate.columns == (0, 2)  # the tip reads x and θ only
    # pairs anywhere in the box, and pairs close together (where the Jacobian bound is tight)
    a = rng.uniform(*BOX, (20_000, 4))
    b = np.concatenate([rng.uniform(*BOX, (10_000, 4)),
                        np.clip(a[10_000:] + 1e-4 * rng.normal(size=(10_000, 4)), *BOX)])
    moved = np.linalg.norm(tip(a) - tip(b), axis=1)
    error = np.sqrt(np.einsum("ki,ij,kj->k", a - b, W, a - b))
    assert np.all(moved <= certificate.gain * error * (1 + 1e-12))
    # and it is tight: the sampled Jacobian norm is within 1e-3 of it, and short steps in
    # the worst direction at random states move the tip by 99% of it
    assert certificate.sampled <= certificate.gain <= certificate.sampled * (1 + 1e-3)
    start = rng.uniform(BOX[0] + 1e-3, BOX[1] - 1e-3, (500, 4))
    _, _, right = np.linalg.svd(system.body_jacobian(start) @ V)
    step = 1e-6 * right[:, 0] @ V.T                                # ‖step‖_W = 1e-6
    ratio = np.linalg.norm(tip(start + step) - tip(start), axis=1) / 1e-6
    assert ratio.max() >= 0.99 * certificate.gain


def test_the_lifted_rows_are_the_tips_rows_linearised():
    rng = np.random.default_rng(0)
    system = cartpole()
    body = body_of(system, Erosion(np.full(5, 0.1), region=BOX))
    assert isinstance(body, DeclaredBody) and body.columns == (0, 2)
    states = rng.uniform(*BOX, (6, 4))
    normals = rng.normal(size=(6, 3, 2))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    offsets = rng.normal(size=(6, 3))
    rows, lifted = body.lift(normals, offsets, states)
    moved = states + 1e-3 * rng.normal(size=states.shape)
    P = system.body_jacobian(states)
    linearised = tip(states) + np.einsum("kin,kn->ki", P, moved - states)
    expected = np.einsum("kji,ki->kj", normals, linearised) - offsets
    got = np.einsum("kjc,kc->kj", rows, moved[:, [0, 2]]) - lifted
    assert np.allclose(got, expected, atol=1e-12)
    # the tube's discs around the tip: κ r_t, with κ the Euclidean gain (√2 at θ = 0)
    assert np.allclose(body.erosion.radii / 0.1, body.certificate.gain)
    assert body.certificate.gain == pytest.approx(np.sqrt(2.0), rel=1e-4)


def test_a_body_that_is_the_first_two_states_stays_planar():
    system = cartpole(["x", "v"])
    assert not system.body_declared
    assert isinstance(body_of(system, Erosion(np.full(3, 0.1))), PlanarBody)


def test_a_body_that_cannot_be_bounded_is_refused_naming_it():
    erosion = Erosion(np.full(3, 0.1), region=BOX)
    with pytest.raises(ParameterError, match=r"^system\.body = .*floor may switch"):
        body_of(cartpole(["x + 0.1 * floor(10 * theta)", "1.0"]), erosion)
    unbounded = Erosion(np.full(3, 0.1),
                        region=(np.array([-1.0, -1.0, -np.inf, -1.0]), BOX[1]))
    with pytest.raises(ParameterError, match=r"theta is unbounded in the box"):
        body_of(cartpole(), unbounded)
    with pytest.raises(CertificateError, match=r"system\.body\[1\]: a division may be "
                                               r"undefined \(near .*theta = 0"):
        body_gain(cartpole(["x", "1 / theta"]).body_tapes(), *BOX)


def test_a_body_that_jumps_where_an_angle_wraps_is_refused():
    declaration = yaml.safe_load((CONF_DIR / "system" / "unicycle_lookahead_declared.yaml")
                                 .read_text())
    erosion = Erosion(np.full(3, 0.1), region=(np.array([-1.0, -1.0, -np.pi]),
                                               np.array([1.0, 1.0, np.pi])))
    # its own body, q - ℓ h(θ), is periodic in θ
    assert isinstance(body_of(DeclaredSystem(declaration), erosion), DeclaredBody)
    declaration["body"] = ["q_x + 0.1 * theta", "q_y"]
    with pytest.raises(ParameterError, match=r"periodic in the angle theta"):
        body_of(DeclaredSystem(declaration), erosion)


def test_acados_refuses_a_declared_body(load_config):
    from pipeline.assemble import build_model
    from pipeline.mpc.acados import AcadosProblem

    cfg = load_config("scenario=cartpole_ledge", "bound=liu", "system.lipschitz=estimated",
                      "system.T=5", "mpc.horizon=5")
    model = build_model(cfg)
    with pytest.raises(ParameterError, match=r"^mpc\.backend = 'acados'.*declared body"):
        AcadosProblem(model.system, cfg.closed_loop_scenario, model.erosion, cfg.mpc_settings)


FAST_SYNTHESIS = ("bound.budget=5000", "bound.metric.conditions=[100]", "bound.refits=2",
                  "bound.metric.tol=1e-3")
LEDGE = (-0.95, -0.85)  # the ledge's span in x_tip (conf/scenario/cartpole_ledge.yaml)


def checked_clear(run, cfg, body) -> tuple[np.ndarray, np.ndarray]:
    """A noise-free closed loop's checks at its body, by the test's own ``body`` map: every
    step solved and verified, the actual body clear of the obstacles, the nominal clear of
    them inflated by κ r_t and touching that inflation (the row was active). Returns the
    nominal and actual states."""
    measured = run.summary.measured
    assert measured.feasible_every_step and measured.fallback_count == 0
    assert run.body_radii is not None and run.body_radii[-1] > 0
    x, X = run.loop.x, run.loop.X
    scenario = cfg.closed_loop_scenario
    assert np.all(scenario.min_clearance(body(X)) > 0)
    inflated = scenario.min_clearance(body(x), run.body_radii)
    assert np.all(inflated >= -1e-6) and inflated.min() < 1e-3
    assert np.allclose(run.steps["clearance_actual"], scenario.min_clearance(body(X)))
    return x, X


@pytest.mark.slow
def test_the_mpc_keeps_the_pole_tip_clear_of_the_ledge(load_config, tmp_path):
    """Noise-free, with a quickly synthesised metric (pipeline/synthesis.py): every step
    solved and verified at the tip, which passes over the ledge clear of it inflated by
    κ r_t, while the same MPC with the ledge out of reach dips the tip into the inflated
    ledge (so the body's rows, not luck, kept it out)."""
    from pipeline.tasks.closed_loop import run_closed_loop

    # the two runs share one metric, synthesised once into a store of the test's own
    fast = (*FAST_SYNTHESIS, f"bound.metric.cache={tmp_path}")
    cfg = load_config("scenario=cartpole_ledge", "sim.noise=false", *fast)
    run = run_closed_loop(cfg, {})
    # judged at the tip, by hand
    x, _ = checked_clear(run, cfg, tip)
    over = (tip(x)[:, 0] > LEDGE[0]) & (tip(x)[:, 0] < LEDGE[1])
    assert over.any() and tip(x)[-1, 0] > -0.3

    out_of_reach = "scenario.obstacles=[{kind: polygon, vertices: [[-0.95, 0.0], [-0.85, 0.0], " \
        "[-0.85, 0.1], [-0.95, 0.1]]}]"
    free = run_closed_loop(load_config("scenario=cartpole_ledge", "sim.noise=false",
                                       out_of_reach, *fast), {})
    # the ledge inflated by κ r_t, where the first run's nominal tip had to stay out
    ledge = load_config("scenario=cartpole_ledge").closed_loop_scenario
    assert ledge.min_clearance(tip(free.loop.x), run.body_radii).min() < -1e-4


def end_effector(states: np.ndarray) -> np.ndarray:
    """The arm's end effector by hand (links of 0.5 m), independent of the declaration."""
    q1, q12 = states[..., 0], states[..., 0] + states[..., 1]
    return 0.5 * np.stack([np.cos(q1) + np.cos(q12), np.sin(q1) + np.sin(q12)], -1)


@pytest.mark.slow
def test_the_arm_keeps_its_end_effector_clear_of_the_disc(load_config, tmp_path):
    """The two-link arm under computed torque with a model error (scenario=two_link_arm_reach),
    noise-free with a quickly synthesised metric: its L_M certified below 1, every step
    solved and verified at the end effector, which touches the disc inflated by κ r_t and
    stays clear of it, while the stabiliser alone sweeps through the disc itself."""
    from pipeline.assemble import build_model
    from pipeline.tasks.closed_loop import run_closed_loop

    # the arm's own quick synthesis: its best metric is a well-conditioned one (cond 3)
    quick = ("bound.budget=10000", "bound.metric.conditions=[3]", "bound.refits=1",
             "bound.metric.tol=1e-3")
    cfg = load_config("scenario=two_link_arm_reach", "sim.noise=false", *quick,
                      f"bound.metric.cache={tmp_path}")
    assert build_model(cfg).L < 1.0  # from the test's store: certified once
    run = run_closed_loop(cfg, {})
    _, X = checked_clear(run, cfg, end_effector)
    assert np.linalg.norm(end_effector(X[-1]) - end_effector(np.array(cfg.scenario.goal))) < 0.01
    # the stabiliser alone (u = 0) from the same start: through the disc
    assert run.stabiliser_nominal is not None
    assert cfg.closed_loop_scenario.min_clearance(end_effector(run.stabiliser_nominal)).min() < 0


@pytest.mark.slow
def test_the_bicycle_overtakes_the_car_at_every_step(load_config, tmp_path):
    """The kinematic bicycle in the frame of its moving reference (scenario=bicycle_overtake),
    noise-free with a quickly synthesised metric: L_M certified below 1, a verified plan at
    every step, the car (a disc in this frame) cleared by the actual and its inflation by
    the nominal, the reference reached, while the stabiliser alone drives through the car."""
    from pipeline.assemble import build_model
    from pipeline.tasks.closed_loop import run_closed_loop

    quick = ("bound.budget=10000", "bound.metric.conditions=[3]", "bound.refits=1",
             "bound.metric.tol=1e-3")
    cfg = load_config("scenario=bicycle_overtake", "sim.noise=false", *quick,
                      f"bound.metric.cache={tmp_path}")
    model = build_model(cfg)
    assert model.L < 1.0
    run = run_closed_loop(cfg, {})
    measured = run.summary.measured
    assert measured.feasible_every_step and measured.fallback_count == 0
    scenario = cfg.closed_loop_scenario
    x, X = run.loop.x, run.loop.X
    assert np.all(scenario.min_clearance(X[:, :2]) > 0)
    # the car inflated by the tube's shadow (an ellipse in the plane) at each t
    inflated = model.erosion.clearance(scenario.obstacles, x[:, :2], np.arange(len(x)))
    assert np.all(inflated >= -1e-6) and inflated.min() < 1e-3
    # and the disc around that shadow is not what it kept clear of: the ellipse is narrower
    assert scenario.min_clearance(x[:, :2], model.erosion.reach).min() < inflated.min()
    assert np.linalg.norm(X[-1] - np.array(cfg.scenario.goal)) < 0.02
    assert run.stabiliser_nominal is not None
    assert scenario.min_clearance(run.stabiliser_nominal[:, :2]).min() < 0
