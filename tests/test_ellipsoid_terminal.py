"""The Lyapunov ellipsoid terminal set: invariant where a ball cannot be (‖A + BK‖₂ > 1).

On ampyc's segway a ball at the goal loses sampled states under the closed loop; the
ellipsoid ``{‖S e‖ <= r}``, ``S = P^½``, ``Jᵀ P J - P = -I``, keeps all of them, and the MPC
reaches it on every backend."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ParameterError
from pipeline.scenarios import parse_scenario
from pipeline.tasks.closed_loop import run_closed_loop
from pipeline.terminal import EllipsoidTerminal


def test_a_ball_is_refused_and_the_ellipsoid_is_invariant(load_config):
    ball = load_config("scenario=ampyc_segway_smpc", "scenario.terminal={kind: ball, radius: 0.1}",
                       "sim.n_trajectories=1", "sim.noise=false", "sim.workers=1")
    with pytest.raises(ParameterError, match="left it"):
        run_closed_loop(ball, {})
    cfg = load_config("scenario=ampyc_segway_smpc", "sim.n_trajectories=1", "sim.noise=false",
                      "sim.workers=1")
    terminal = cfg.closed_loop_scenario.terminal
    assert isinstance(terminal, EllipsoidTerminal)
    # the level set is invariant under e⁺ = J e: sampled boundary points stay inside
    J = np.array([[1.0, 0.1], [0.35462 - 1.3058, 0.85 - 0.9451]])
    angles = np.linspace(0, 2 * np.pi, 400)
    boundary = (terminal.radius * np.stack([np.cos(angles), np.sin(angles)], -1)
                @ np.linalg.inv(terminal.shape).T)
    assert np.all(terminal.inside(boundary @ J.T, tol=1e-12))
    assert np.linalg.svd(terminal.shape, compute_uv=False).min() == pytest.approx(1.0)


@pytest.mark.parametrize("backend", ["direct", "cvxpy", "daqp"])
def test_the_mpc_reaches_the_ellipsoid(load_config, backend):
    cfg = load_config("scenario=ampyc_segway_smpc", "scenario.start=[0.2,0.3]", "delta=0.1",
                      "sim.n_trajectories=1", "sim.noise=false", "sim.workers=1",
                      f"mpc.backend={backend}")
    run = run_closed_loop(cfg, {})
    row = run.summary.row()
    assert row["feasible"] and row["terminal_reached"], row
    assert row["path_safety_rate"] == 1.0


def test_an_unstable_closed_loop_has_no_lyapunov_ellipsoid(load_config):
    cfg = load_config("scenario=ampyc_segway_smpc")
    system_cfg = cfg.system
    with pytest.raises(ParameterError, match="spectral radius"):
        parse_scenario({**_raw_scenario(), "terminal": {"kind": "ellipsoid", "radius": 0.1}},
                       _unstable(system_cfg))


def _raw_scenario() -> dict:
    return {"name": "s", "start": [0.1, 0.0], "goal": [0.0, 0.0], "d_min": 1.0,
            "layout": None, "obstacles": []}


def _unstable(_):
    from pipeline.systems import from_config

    return from_config("unstable", {}, declaration={
        "name": "unstable", "states": ["a", "b"], "inputs": ["u"],
        "input_box": {"low": [-1.0], "high": [1.0]}, "goal": [0.0, 0.0],
        "next": {"a": "1.2 * a + b", "b": "b + u"}})


def test_a_body_the_mpc_would_not_protect_is_refused(load_config):
    """A declared body is what the MPC keeps clear (pipeline/mpc/body.py), but only the
    handover set checks its terminal continuation there: with a ball or ellipsoid set a body
    elsewhere is refused, not judged in one place and ignored in the other."""
    swapped = load_config("scenario=ampyc_segway_smpc", "+system.body=[rate, angle]",
                          "scenario.obstacles=[{kind: circle, center: [-0.5, -0.5], "
                          "radius: 0.05}]",
                          "sim.n_trajectories=1", "sim.noise=false", "sim.workers=1")
    with pytest.raises(ParameterError) as info:
        run_closed_loop(swapped, {})
    assert str(info.value).startswith("scenario.terminal = ")
    assert "a handover set with a declared system.body" in str(info.value)
    same = load_config("scenario=ampyc_segway_smpc", "+system.body=[angle, rate]",
                       "scenario.start=[0.2,0.3]", "delta=0.1", "sim.n_trajectories=1",
                       "sim.noise=false", "sim.workers=1")
    assert run_closed_loop(same, {}).summary.row()["feasible"]
