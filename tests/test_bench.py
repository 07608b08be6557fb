"""The benchmark's measurements are consistent (a smoke test: it asserts nothing about speed)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.bench import timing as bench
from pipeline.mpc import acados


def test_timing_of_a_short_closed_loop_is_consistent():
    cfg, model, radii = bench.load("scenario=unicycle_gap")
    r = bench.time_controller("rti", cfg, model, radii, steps=3)
    assert r["steps"] == 3 and r["solved_steps"] == 3
    assert 0 < r["solver_share"] <= 1
    assert r["step_ms_p90"] >= r["step_ms_median"] > 0
    assert r["min_clearance"] > 0  # the first steps are far from the wall


def test_markdown_has_one_line_per_controller_and_the_speed_up():
    step = {"steps": 30, "step_ms_median": 20.0, "step_ms_p90": 30.0, "solver_ms_median": 10.0,
            "solver_share": 0.5, "iterations_median": 10, "solved_steps": 30,
            "closed_loop_s": 0.6, "min_clearance": 0.15}
    results = {"machine": bench.machine(),
               "steps": {"unicycle": {"cvxpy": {**step, "step_ms_median": 80.0},
                                      "scp": step, "rti": {**step, "step_ms_median": 2.0}}},
               "monte_carlo": [{"n": 10, "workers": 2, "backend": "rti", "wall_s": 3.0,
                                "per_trajectory_s": 0.6, "safe": 10, "peak_worker_mib": 170}]}
    text = bench.markdown(results)
    assert "| unicycle | cvxpy | 30 | 80.00 |" in text
    assert "speed-up scp vs cvxpy | | 4.0x" in text and "speed-up rti vs scp | | 10.0x" in text
    assert "| unicycle | rti | 10 | 2 | 3.0 | 0.600 | 10/10 | -/- | 170 |" in text


def test_casadi_baseline_refuses_non_circular_obstacles():
    pytest.importorskip("casadi")
    from pipeline.bench.casadi_nmpc import CasadiNMPC

    cfg, model, radii = bench.load(
        "scenario=unicycle_gap",
        "scenario.obstacles=[{kind:polygon,vertices:[[1,2],[1.5,2],[1,2.5]]}]")
    with pytest.raises(ValueError, match="circular"):
        CasadiNMPC(model.system, cfg.scenario, radii, cfg.mpc)


def test_the_dense_qp_is_benched_only_where_the_cost_is_quadratic():
    unicycle, quadrotor = (bench.load(f"scenario={s}")[0]
                           for s in ("unicycle_gap", "quadrotor_obstacle"))
    assert not any("daqp" in k for k in bench.kinds_for(unicycle))
    assert {"rti-daqp", "scp-daqp", "rti", "scp", "cvxpy"} <= set(bench.kinds_for(quadrotor))
    cfg, model, radii = bench.load("scenario=quadrotor_obstacle")
    r = bench.time_controller("rti-daqp", cfg, model, radii, steps=5)
    assert r["solved_steps"] == 5 and r["min_clearance"] > 0


@pytest.mark.slow
def test_agreement_pairs_the_seeds_of_both_schemes():
    cfg, _, radii = bench.load("scenario=unicycle_gap", "T=12", "mpc.horizon=8")
    r = bench.agreement(cfg, radii, count=3, workers=1)
    assert r["rti_steps"] == r["scp_steps"] == 36
    assert 0 <= r["rti_safe"] <= 3 and abs(r["mean_cost_difference"]) < 1
    text = bench.agreement_markdown({"machine": bench.machine(), **r})
    assert "| rti | " in text and "| scp | " in text and "Mean cost of rti" in text


def test_the_acados_tree_is_unpacked_without_the_wheels_casadi(tmp_path):
    import zipfile

    wheel = tmp_path / "comma_deps_acados-0-py3-none-any.whl"
    data = "comma_deps_acados-0.data/purelib/"
    with zipfile.ZipFile(wheel, "w") as archive:
        for name in ("acados/install/lib/libacados.so", "acados/install/bin/t_renderer",
                     "acados/install/include/acados_c/x.h",
                     "acados/acados_template/__init__.py", "casadi/__init__.py",
                     "acados/__init__.py"):
            archive.writestr(data + name, name)
    root = tmp_path / "acados"
    acados.install(wheel, root)
    assert (root / "lib" / "libacados.so").read_text() == "acados/install/lib/libacados.so"
    assert (root / "interfaces" / "acados_template" / "acados_template" / "__init__.py").exists()
    assert (root / "bin" / "t_renderer").stat().st_mode & 0o111
    assert not any("casadi" in str(p) for p in root.rglob("*"))


def test_make_test_runs_the_acados_tests():
    """``make test`` unpacks acados and sets EROSION_REQUIRE_ACADOS: its tests must then run,
    never skip."""
    if os.environ.get("EROSION_REQUIRE_ACADOS") != "1":
        pytest.skip("only under make test, which unpacks acados")
    assert acados.available(), "make test unpacked acados; pipeline.mpc.acados cannot load it"


@pytest.mark.slow
@pytest.mark.skipif(not acados.available(),
                    reason="acados is unpacked by make bench (pipeline/mpc/acados.py)")
def test_acados_solves_the_unicycle_gap_and_its_plans_are_checked():
    cfg, model, radii = bench.load("scenario=unicycle_gap")
    assert "acados" in bench.kinds_for(cfg)
    r = bench.time_controller("acados", cfg, model, radii, steps=cfg.T)
    assert r["solved_steps"] >= cfg.T - 2
    assert 1 <= r["verified_steps"] <= cfg.T and r["min_clearance"] > 0


@pytest.mark.slow
@pytest.mark.skipif(not acados.available(),
                    reason="acados is unpacked by make bench (pipeline/mpc/acados.py)")
def test_an_unconverged_acados_qp_is_not_a_solved_step():
    """With acados's own QP defaults HPIPM stops at its cap at every unicycle step, and
    SQP-RTI still returns 0: the step must count as unsolved. With mpc.acados_qp_tol every
    QP converges."""
    cfg, model, radii = bench.load("scenario=unicycle_gap", "mpc.acados_qp_tol=null",
                                   "mpc.acados_qp_iter_max=null")
    default = bench.time_controller("acados", cfg, model, radii, steps=10)
    assert default["qp_converged"] < default["qp_steps"]
    assert default["solved_steps"] == default["qp_converged"]
    cfg, model, radii = bench.load("scenario=unicycle_gap")
    tuned = bench.time_controller("acados", cfg, model, radii, steps=10)
    assert tuned["qp_converged"] == tuned["qp_steps"] == 10
    assert tuned["solved_steps"] == 10 and tuned["qp_iterations_max"] < 100


@pytest.mark.slow
@pytest.mark.skipif(not acados.available(),
                    reason="acados is unpacked by make bench (pipeline/mpc/acados.py)")
@pytest.mark.parametrize("scenario", ["unicycle_gap", "quadrotor_obstacle"])
def test_the_acados_backend_applies_only_verified_plans(scenario):
    from pipeline.mpc import AcadosRTI, StepStatus

    cfg, model, radii = bench.load(f"scenario={scenario}", "mpc.backend=acados", "T=60")
    controller = bench.make("rti-acados", cfg, model, radii)
    assert isinstance(controller, AcadosRTI)
    checked = []
    verified = controller.verified

    def recording(plan_x, t, witness, plan_u):
        result = verified(plan_x, t, witness, plan_u)
        checked.append(result.ok)
        return result

    controller.verified = recording
    from pipeline.sim.rollout import closed_loop

    loop = closed_loop(model.system, controller, None, cfg.scenario.start, cfg.T,
                       np.random.default_rng(0))
    solved = [s for s in loop.steps if s.status == StepStatus.SOLVED]
    assert len(solved) >= cfg.T - 5 and all(s.plan_clearance >= -1e-6 for s in solved)
    # every step's plan went through the verification; the applied ones passed it
    assert checked.count(True) >= len(solved) - 1
    assert cfg.scenario.min_clearance(loop.X[:, :2]).min() > 0


def test_the_acados_backend_is_refused_where_it_cannot_run(monkeypatch):
    from pipeline import compose
    from pipeline.errors import ParameterError

    with pytest.raises(ParameterError, match=r"mpc\.scheme = 'scp' is invalid: allowed rti"):
        compose.load("scenario=unicycle_gap", "mpc.backend=acados", "mpc.scheme=scp")
    monkeypatch.setattr(acados, "available", lambda: False)
    with pytest.raises(ParameterError, match="acados is not unpacked"):
        compose.load("scenario=unicycle_gap", "mpc.backend=acados")


@pytest.mark.parametrize("scenario", ["unicycle_gap", "quadrotor_obstacle"])
def test_the_casadi_model_of_a_paper_class_equals_its_step(scenario):
    from pipeline.systems.base import wrap_angle

    _, model, _ = bench.load(f"scenario={scenario}")
    system = model.system
    f = acados.symbolic_successor(system)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.uniform(-2, 2, system.n) + np.r_[1.5, 1.5, np.zeros(system.n - 2)]
        u = rng.uniform(system.u_low, system.u_high)
        value = np.asarray(f(x, u), dtype=float).ravel()
        for i in system.angle_indices:
            value[i] = wrap_angle(value[i])
        np.testing.assert_allclose(value, system.step(x, u), rtol=0, atol=1e-12)
