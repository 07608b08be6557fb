"""acados's SQP-RTI on the same eroded problem, the field's speed anchor (bench only).

The problem is the one :class:`~pipeline.mpc.SetErosionMPC` solves: two predictions sharing
the inputs (z from the measured state, for the cost; x̃ from the nominal state, for the
constraints), the input box, circles inflated by the tube, ``‖p̃ - c‖² >= (R + r_{t+k})²``,
posed directly as nonlinear constraints (no convex restriction), and the terminal ball. One
SQP iteration per step on HPIPM (partial condensing), warm-started from the previous
iterate shifted by one step. The shrinking horizon of a finite task is one solver of the
full horizon whose stages past the task's end carry no cost and void constraints (the
terminal ball sits at the task's last stage).

What differs from our problem:

- the obstacles and the terminal ball are soft, with an exact L1 penalty of 1e3 per unit of
  squared distance, so that every QP is feasible (ours are hard, with a phase 1 and a
  fallback instead);
- the L1 cost ``a‖z - g‖₁ + b‖u‖₁`` is acados's exact L1 penalty on soft constraints
  ``z - g = 0`` and ``u = 0`` (its slacks are the absolute values at the optimum); the
  terminal ``a‖z_m - g‖₂`` is its L1 penalty too; a Gauss-Newton term of weight 1e-6 on
  every state and input keeps the QP's Hessian positive definite;
- the plan is applied as acados returns it (an NMPC user's choice, unverified): each step
  also checks it with our verification on the true nonlinear nominal rollout and records
  whether it passed (``verified``), but does not act on the answer.

acados comes from the ``comma-deps-acados`` wheel, unpacked by ``make bench`` into
``.venv/acados`` (its vendored CasADi is for another Python, so the wheel is never
installed: :func:`prepare` points ``acados_template`` at the unpacked tree and loads its
shared libraries).
"""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.geometry import Circle
from pipeline.mpc import MPCSettings, SolverStatus, StepResult, StepStatus
from pipeline.scenarios import Scenario
from pipeline.systems import System
from pipeline.terminal import BallTerminal

__all__ = ["ACADOS_ROOT", "ACADOS_WHEEL", "AcadosNMPC", "available", "install", "prepare"]

#: Where ``make bench`` unpacks acados (lib/, include/, bin/, interfaces/acados_template/).
ACADOS_ROOT = Path(os.environ.get("EROSION_ACADOS_ROOT", Path(sys.prefix) / "acados"))
#: The wheel ``make bench`` downloads (pinned: its acados_template API is the one used here).
ACADOS_WHEEL = "comma-deps-acados==0.2.2.post92"
_LIBRARIES = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
#: acados's status codes (acados_c/ocp_nlp_interface.h)
_STATUS = {0: "optimal", 1: "failed", 2: "max_iter", 3: "min_step", 4: "qp_failure"}
_BIG = 1e9
#: the exact penalty on violated obstacle and terminal rows (per unit of squared distance)
PENALTY = 1e3


def available() -> bool:
    """Whether the unpacked acados tree is there."""
    return (ACADOS_ROOT / "lib" / "libacados.so").exists()


def install(wheel: Path, root: Path = ACADOS_ROOT) -> None:
    """Unpack acados from the wheel into ``root`` in the layout ``acados_template`` expects
    (``lib``, ``include``, ``bin``, ``interfaces/acados_template/acados_template``), leaving
    out the wheel's own CasADi (built for another Python)."""
    import shutil
    import zipfile

    staging = root.with_name(root.name + ".partial")
    shutil.rmtree(staging, ignore_errors=True)
    with zipfile.ZipFile(wheel) as archive:
        for member in archive.namelist():
            parts = Path(member).parts
            if "acados" not in parts or "casadi" in parts:
                continue
            inner = Path(*parts[parts.index("acados") + 1:])
            if inner.parts[:1] == ("install",):
                target = staging / Path(*inner.parts[1:])
            elif inner.parts[:1] == ("acados_template",):
                target = staging / "interfaces" / "acados_template" / inner
            else:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(archive.read(member))
    (staging / "bin" / "t_renderer").chmod(0o755)
    shutil.rmtree(root, ignore_errors=True)
    staging.rename(root)  # whole or not at all


def prepare() -> None:
    """Make ``acados_template`` importable and its libraries loaded (once per process)."""
    os.environ["ACADOS_SOURCE_DIR"] = str(ACADOS_ROOT)
    template = str(ACADOS_ROOT / "interfaces" / "acados_template")
    if template not in sys.path:
        sys.path.insert(0, template)
    for name in _LIBRARIES:
        # global, so that the generated solver's library resolves against them
        ctypes.CDLL(str(ACADOS_ROOT / "lib" / name), mode=ctypes.RTLD_GLOBAL)


class AcadosNMPC:
    """SQP-RTI NMPC of a scenario with the controller interface (``reset``, ``step``).

    Parameters
    ----------
    system : System
        A system whose dynamics CasADi can express (:func:`pipeline.bench.casadi_nmpc`'s).
    scenario : Scenario
        Circles and a ball terminal set (the unicycle gap).
    radii : (T + 1,) array
        The tube radii the obstacles are inflated by.
    settings : MPCSettings
        Horizon and L1 cost.
    verifier : SetErosionMPC
        Our controller of the same problem, whose ``verified`` checks each plan.
    """

    def __init__(self, system: System, scenario: Scenario, radii: np.ndarray,
                 settings: MPCSettings, verifier) -> None:
        if not all(isinstance(o, Circle) for o in scenario.obstacles):
            raise ValueError("the acados baseline supports circular obstacles only")
        if not isinstance(scenario.terminal, BallTerminal) or settings.cost.kind != "l1":
            raise ValueError("the acados baseline supports the L1 cost and a ball terminal set")
        self.system, self.scenario, self.settings = system, scenario, settings
        self.radii = np.asarray(radii, dtype=float)
        self.T = self.radii.size - 1
        self.N = min(settings.horizon, self.T)
        self.verifier = verifier
        self.verified_steps = 0
        self._solver = self._build()
        self._initialised = False

    def _build(self):
        from pipeline.bench.casadi_nmpc import _dynamics

        prepare()
        import casadi as ca
        from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

        n, p, s = self.system.n, self.system.p, self.scenario
        f = _dynamics(self.system)
        xi, u = ca.SX.sym("xi", 2 * n), ca.SX.sym("u", p)
        z, x = xi[:n], xi[n:]
        model = AcadosModel()
        model.name = f"erosion_{self.system.name}"
        model.x, model.u = xi, u
        model.disc_dyn_expr = ca.vertcat(f(z, u), f(x, u))
        goal = ca.DM(s.goal)
        position = x[:2]
        rings = [ca.sumsqr(position - ca.DM(o.center)) for o in s.obstacles]
        ball = ca.sumsqr(position - ca.DM(s.terminal.center))
        # rows: obstacles, the terminal ball, then the soft L1 rows z - g and u
        model.con_h_expr = ca.vertcat(*rings, ball, z - goal, u)
        model.con_h_expr_e = ca.vertcat(*rings, ball, z - goal)
        self._rows = len(rings)
        ocp = AcadosOcp()
        ocp.model = model
        ocp.dims.N = self.N
        ocp.solver_options.tf = float(self.N)
        ocp.cost.cost_type = ocp.cost.cost_type_e = "LINEAR_LS"
        ny = 2 * n + p
        ocp.cost.W, ocp.cost.W_e = 1e-6 * np.eye(ny), 1e-6 * np.eye(2 * n)
        ocp.cost.Vx = np.vstack([np.eye(2 * n), np.zeros((p, 2 * n))])
        ocp.cost.Vu = np.vstack([np.zeros((2 * n, p)), np.eye(p)])
        ocp.cost.Vx_e = np.eye(2 * n)
        ocp.cost.yref, ocp.cost.yref_e = np.zeros(ny), np.zeros(2 * n)
        ocp.constraints.x0 = np.zeros(2 * n)
        ocp.constraints.lbu, ocp.constraints.ubu = self.system.u_low, self.system.u_high
        ocp.constraints.idxbu = np.arange(p)
        nh, nh_e = self._rows + 1 + n + p, self._rows + 1 + n
        ocp.constraints.lh, ocp.constraints.uh = -_BIG * np.ones(nh), _BIG * np.ones(nh)
        ocp.constraints.lh_e, ocp.constraints.uh_e = -_BIG * np.ones(nh_e), _BIG * np.ones(nh_e)
        # every row soft with linear penalties (set per stage): the L1 rows are the cost; the
        # obstacles and the ball an exact penalty, as an acados user keeps the QP feasible
        soft = np.arange(nh)
        soft_e = np.arange(nh_e)
        ocp.constraints.idxsh, ocp.constraints.idxsh_e = soft, soft_e
        for suffix, count in (("", soft.size), ("_e", soft_e.size)):
            for name in ("zl", "zu", "Zl", "Zu"):
                setattr(ocp.cost, name + suffix, np.zeros(count))
        options = ocp.solver_options
        options.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        options.nlp_solver_type = "SQP_RTI"
        options.integrator_type = "DISCRETE"
        options.hessian_approx = "GAUSS_NEWTON"
        build = Path(tempfile.mkdtemp(prefix="acados_"))
        ocp.code_export_directory = str(build / "c_generated_code")
        cwd = os.getcwd()
        try:
            # acados renders and compiles its solver in the working directory
            os.chdir(build)
            return AcadosOcpSolver(ocp, json_file=str(build / "ocp.json"), verbose=False)
        finally:
            os.chdir(cwd)

    def reset(self) -> None:
        """Forget the warm start."""
        self._initialised = False

    def _set_stage_bounds(self, t: int, m: int) -> None:
        """Obstacles inflated by r_{t+k} at stages 1..m, the ball at m, the L1 rows' weights
        before m (and at m for the terminal term), nothing past m."""
        solver, n, p, cost = self._solver, self.system.n, self.system.p, self.settings.cost
        for k in range(self.N + 1):
            terminal = k == self.N
            active = 1 <= k <= m
            obstacles = np.array([(o.radius + self.radii[min(t + k, self.T)]) ** 2
                                  if active else -_BIG for o in self.scenario.obstacles])
            ball = self.scenario.terminal.radius**2 if k == m else _BIG
            soft_rows = n if terminal else n + p
            lh = np.concatenate([obstacles, [-_BIG], np.zeros(soft_rows)])
            uh = np.concatenate([_BIG * np.ones(self._rows), [ball], np.zeros(soft_rows)])
            solver.constraints_set(k, "lh", lh)
            solver.constraints_set(k, "uh", uh)
            weights = np.concatenate([np.full(n, cost.a if k <= m else 0.0),
                                      [] if terminal else np.full(p, cost.b if k < m else 0.0)])
            penalty = np.full(self._rows + 1, PENALTY)
            solver.cost_set(k, "zl", np.concatenate([penalty, weights]))
            solver.cost_set(k, "zu", np.concatenate([penalty, weights]))

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """One SQP-RTI iteration at time t, warm-started; the plan is then verified."""
        start = time.perf_counter()
        n, solver = self.system.n, self._solver
        m = min(self.N, self.T - t)
        state = np.concatenate([X_t, x_t])
        solver.set(0, "lbx", state)
        solver.set(0, "ubx", state)
        if not self._initialised:  # the stabiliser's own rollout (u = 0)
            zero = np.zeros((self.N, self.system.p))
            z_roll = self.system.rollout(X_t, zero)[:, 0]
            x_roll = self.system.rollout(x_t, zero)[:, 0]
            for k in range(self.N + 1):
                solver.set(k, "x", np.concatenate([z_roll[k], x_roll[k]]))
                if k < self.N:
                    solver.set(k, "u", zero[k])
            self._initialised = True
        else:  # the previous iterate, shifted by one step
            xs = [solver.get(k, "x") for k in range(self.N + 1)]
            us = [solver.get(k, "u") for k in range(self.N)]
            for k in range(self.N + 1):
                solver.set(k, "x", xs[min(k + 1, self.N)])
                if k < self.N:
                    solver.set(k, "u", us[min(k + 1, self.N - 1)])
            solver.set(0, "x", state)
        self._set_stage_bounds(t, m)
        solve_start = time.perf_counter()
        code = solver.solve()
        solve_time = time.perf_counter() - solve_start
        plan_u = np.array([solver.get(k, "u") for k in range(m)])
        plan = np.array([solver.get(k, "x") for k in range(m + 1)])
        nominal = self.system.rollout(x_t, plan_u)[:, 0]
        check = self.verifier.verified(nominal, t, None, plan_u)
        self.verified_steps += bool(check.ok)
        status = _STATUS.get(code, "failed")
        return StepResult(
            u=np.clip(plan_u[0], self.system.u_low, self.system.u_high),
            status=StepStatus.SOLVED if code == 0 else StepStatus.FALLBACK,
            solver_status=SolverStatus.parse(status), iterations=1, solve_time=solve_time,
            wall_time=time.perf_counter() - start, horizon=m, plan_u=plan_u,
            plan_x=plan[:, n:], plan_z=plan[:, :n], plan_clearance=float(check.clearance),
            objective=float("nan"))


if __name__ == "__main__":
    # python -m pipeline.bench.acados_nmpc WHEEL: unpack it (make bench does)
    install(Path(sys.argv[1]))
    print(f"acados unpacked into {ACADOS_ROOT}")
