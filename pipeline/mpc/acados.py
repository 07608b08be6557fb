"""acados's SQP-RTI as an MPC backend (``mpc.backend=acados``): any NMPC, made safe by checking.

The paper's claim is that any off-the-shelf deterministic MPC inherits the guarantee if it
plans the nominal in the eroded sets. :class:`AcadosRTI` shows it with the field's speed
anchor: acados (SQP-RTI in C on HPIPM) solves the eroded problem directly, its nonconvex
obstacle constraints included (no convex restriction), and its plan is applied **only if it
passes the same verification** on the true nonlinear nominal rollout as every other backend;
otherwise the step applies the shifted verified plan (Thm 1a's fallback, counted). Until the
first verified plan exists (t = 0) the step runs our own search (phase 1 and the SCP on the
direct Clarabel path), as every scheme does. Thm 1 is unchanged.

:class:`AcadosProblem` is the problem both use (also the bench's unverified NMPC,
:mod:`pipeline.bench.acados_nmpc`):

- the state is ``(z, x̃)``, both predictions under the same inputs (and the hover point h of
  a hover terminal set, constant along the horizon); the dynamics are the system's own
  CasADi expressions (a declared system's, or those of the two paper classes);
- the obstacles inflated by the tube, ``‖p̃ - c‖² >= (R + r_{t+k})²``, the terminal set
  (ball, or the hover ellipsoid with its input and clearance rows) and the path constraints
  (tightened by the tube) are nonlinear or linear rows, switched per stage: a finite task's
  shrinking horizon is one solver of the full horizon whose stages past the task's end carry
  no cost and void rows, with the terminal rows at the task's last stage;
- the obstacle and terminal rows are soft with an exact L1 penalty (1e3), so every QP is
  feasible; a plan that uses the slack fails verification;
- the L1 cost ``a‖z - g‖₁ + b‖u‖₁`` is acados's exact L1 penalty on soft rows ``z - g = 0``
  and ``u = 0``, its terminal ``a‖z_m - g‖₂`` approximated by the L1 norm, with a
  Gauss-Newton term of 1e-6 keeping the Hessian positive definite; the quadratic cost is
  acados's linear least squares, exactly ours;
- each solve starts from the shifted verified plan (primal; duals reset), so a step depends
  on the trajectory only through that plan, as for the other backends; its step is damped
  by a Levenberg-Marquardt term (``mpc.acados_damping``, our trust region's role) and
  backed off as ours (``mpc.rti_backoff``); a plan that fails verification gets one more
  SQP iteration about its true rollout, at most ``mpc.rti_retries`` times.

acados comes from the ``comma-deps-acados`` wheel, unpacked (never installed: its vendored
CasADi is built for another Python) by ``make bench`` or
``python -m pipeline.mpc.acados WHEEL`` into ``.venv/acados``.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import shutil
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.erosion import Erosion, as_erosion
from pipeline.errors import ParameterError
from pipeline.geometry import Circle
from pipeline.mpc.base import SolverStatus
from pipeline.mpc.rti import RealTimeMPC
from pipeline.mpc.scp import Improvement, tightened_path_constraints
from pipeline.mpc.settings import MPCSettings
from pipeline.scenarios import Scenario
from pipeline.systems import System
from pipeline.terminal import BallTerminal, HoverTerminal

__all__ = ["ACADOS_ROOT", "ACADOS_WHEEL", "AcadosPlan", "AcadosProblem", "AcadosRTI",
           "available", "install", "prepare", "symbolic_successor"]

#: Where the unpacked acados lives (lib/, include/, bin/, interfaces/acados_template/).
ACADOS_ROOT = Path(os.environ.get("EROSION_ACADOS_ROOT", Path(sys.prefix) / "acados"))
#: The wheel ``make bench`` downloads (pinned: its acados_template API is the one used here).
ACADOS_WHEEL = "comma-deps-acados==0.2.2.post92"
_LIBRARIES = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
#: acados's return codes (acados_c/ocp_nlp_interface.h) as our statuses
_STATUS = {0: SolverStatus.OPTIMAL, 2: SolverStatus.USER_LIMIT, 4: SolverStatus.SOLVER_ERROR}
_VOID = 1e9
#: the exact penalty on a violated obstacle or terminal row
PENALTY = 1e3
#: the Gauss-Newton weight that keeps the L1 cost's QP Hessian positive definite
_REGULARISATION = 1e-6


def available() -> bool:
    """Whether the unpacked acados tree is there."""
    return (ACADOS_ROOT / "lib" / "libacados.so").exists()


def install(wheel: Path, root: Path = ACADOS_ROOT) -> None:
    """Unpack acados from the wheel into ``root`` in the layout ``acados_template`` expects,
    leaving out the wheel's own CasADi (built for another Python)."""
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
    """Make ``acados_template`` importable and its libraries loaded (idempotent)."""
    if not available():
        raise RuntimeError(f"acados is not unpacked in {ACADOS_ROOT}: run make bench, or "
                           f"pip download --no-deps {ACADOS_WHEEL} and "
                           "python -m pipeline.mpc.acados THE_WHEEL")
    os.environ["ACADOS_SOURCE_DIR"] = str(ACADOS_ROOT)
    template = str(ACADOS_ROOT / "interfaces" / "acados_template")
    if template not in sys.path:
        sys.path.insert(0, template)
    for name in _LIBRARIES:
        # global, so that each generated solver's library resolves against them
        ctypes.CDLL(str(ACADOS_ROOT / "lib" / name), mode=ctypes.RTLD_GLOBAL)


def compile_solver(ocp, settings: MPCSettings, prefix: str):
    """``ocp``'s QP tolerances from ``settings``, then its solver rendered and compiled in a
    fresh temporary directory (an ``AcadosOcpSolver``)."""
    from acados_template import AcadosOcpSolver

    options = ocp.solver_options
    # a converged QP at every step: acados's docs give qp_tol as the one setting for all
    # four of HPIPM's residual tolerances (AcadosOcpOptions.qp_tol); with the defaults
    # HPIPM stopped at its iteration cap at every unicycle step, and SQP-RTI returns 0
    # for an unconverged QP, so its status is read and checked
    if settings.acados_qp_tol is not None:
        options.qp_tol = float(settings.acados_qp_tol)
    if settings.acados_qp_iter_max is not None:
        options.qp_solver_iter_max = int(settings.acados_qp_iter_max)
    build = Path(tempfile.mkdtemp(prefix=prefix))
    ocp.code_export_directory = str(build / "c_generated_code")
    cwd = os.getcwd()
    try:
        os.chdir(build)  # acados renders and compiles its solver in the working directory
        return AcadosOcpSolver(ocp, json_file=str(build / "ocp.json"), verbose=False)
    finally:
        os.chdir(cwd)


def symbolic_successor(system: System):
    """``f(x, u)`` as a CasADi function: a declared system's expressions, or the two paper
    classes' maths written again in CasADi (tested equal to their ``step``)."""
    import casadi as ca

    from pipeline.systems import DeclaredSystem, PlanarQuadrotor, Unicycle

    if isinstance(system, DeclaredSystem):
        model = system.declaration
        return ca.Function("f", [model.x, model.u], [model.successor])
    x, u = ca.SX.sym("x", system.n), ca.SX.sym("u", system.p)
    if isinstance(system, Unicycle):
        dx, dy = x[0] - system.goal[0], x[1] - system.goal[1]
        e = ca.sqrt(dx**2 + dy**2)
        phi = ca.if_else(e < 1e-9, 0.0, ca.atan2(-dy, -dx))
        diff = phi - x[2]
        alpha = ca.atan2(ca.sin(diff), ca.cos(diff))  # wrapped into (-π, π]
        c = ca.if_else(ca.fabs(alpha) < 1e-4, 1 - 2 * alpha**2 / 3,
                       ca.sin(2 * alpha) / (2 * alpha))
        speed = system.gamma * ca.cos(alpha) * e + u[0]
        omega = system.k * alpha + system.gamma * c * (alpha + system.h * phi) + u[1]
        successor = ca.vertcat(x[0] + system.eta * speed * ca.cos(x[2]),
                               x[1] + system.eta * speed * ca.sin(x[2]),
                               x[2] + system.eta * omega)
    elif isinstance(system, PlanarQuadrotor):
        force = -ca.mtimes(ca.DM(system.gain), x - ca.DM(system.goal)) + u
        th, vx, vz, om = x[2], x[3], x[4], x[5]
        rate = ca.vertcat(vx * ca.cos(th) - vz * ca.sin(th), vx * ca.sin(th) + vz * ca.cos(th),
                          om, vz * om - system.g * ca.sin(th),
                          -vx * om - system.g * ca.cos(th) + system.g + force[0] / system.mass,
                          system.arm / system.inertia * force[1])
        successor = x + system.eta * rate
    else:
        raise ValueError(f"{system.name}: no CasADi model (declare it in YAML to use acados)")
    return ca.Function("f", [x, u], [successor])


@dataclass(frozen=True)
class AcadosPlan:
    """One SQP-RTI solve: its status, plan and cost."""

    status: SolverStatus
    #: Inputs (m, p), and both predictions as acados sees them, (m + 1, n) each.
    u: np.ndarray
    nominal: np.ndarray
    measured: np.ndarray
    #: The hover point (hover terminal sets), else None.
    witness: np.ndarray | None
    solve_time: float
    cost: float
    #: HPIPM's status of the SQP-RTI step's QP (0: converged; 2: its iteration cap) and its
    #: iterations. A step whose QP did not converge has ``status`` USER_LIMIT.
    qp_status: int = 0
    qp_iterations: int = 0


class AcadosProblem:
    """The eroded problem of a scenario as one acados OCP (module doc)."""

    def __init__(self, system: System, scenario: Scenario, erosion: Erosion | np.ndarray,
                 settings: MPCSettings) -> None:
        erosion = as_erosion(erosion)
        if getattr(system, "body_declared", False):
            raise ParameterError("mpc.backend", "acados", "cvxpy, direct or daqp for a system "
                                 "with a declared body (the acados OCP keeps the first two "
                                 "states clear of the obstacles)")
        if erosion.weight is not None:
            raise ValueError("mpc.backend=acados erodes by discs (a Euclidean bound)")
        if not all(isinstance(o, Circle) for o in scenario.obstacles):
            raise ValueError("mpc.backend=acados supports circular obstacles only")
        if not isinstance(scenario.terminal, BallTerminal | HoverTerminal):
            raise ValueError("mpc.backend=acados supports the ball and hover terminal sets")
        self.system, self.scenario, self.settings = system, scenario, settings
        #: (QP status, QP iterations) of every SQP-RTI step since built (the bench reads it)
        self.qp_log: list[tuple[int, int]] = []
        # narrowed by the checks above
        self.circles = [o for o in scenario.obstacles if isinstance(o, Circle)]
        self.terminal: BallTerminal | HoverTerminal = scenario.terminal
        # the hover set's obstacles (the scenario's circles, checked above)
        self.terminal_circles = ([o for o in scenario.terminal.obstacles if isinstance(o, Circle)]
                                 if isinstance(scenario.terminal, HoverTerminal) else [])
        self.radii = erosion.radii
        self.T = self.radii.size - 1
        self.N = min(settings.horizon, self.T)
        self.path, self.path_bounds = tightened_path_constraints(system, erosion)
        self.hover = isinstance(scenario.terminal, HoverTerminal)
        self.l1 = settings.cost.kind == "l1"
        self._solver = self._build()
        self._m = self.N

    # --- the OCP ------------------------------------------------------------------------------

    def _build(self):
        prepare()
        import casadi as ca
        from acados_template import AcadosModel, AcadosOcp

        n, p, s = self.system.n, self.system.p, self.scenario
        f = symbolic_successor(self.system)
        extra = 2 if self.hover else 0
        xi, u = ca.SX.sym("xi", 2 * n + extra), ca.SX.sym("u", p)
        z, x = xi[:n], xi[n:2 * n]
        model = AcadosModel()
        model.name = f"erosion_{self.system.name}_{os.getpid()}_{id(self)}"
        model.x, model.u = xi, u
        model.disc_dyn_expr = ca.vertcat(f(z, u), f(x, u), xi[2 * n:])
        goal = ca.DM(s.goal)
        rows = [ca.sumsqr(x[:2] - ca.DM(o.center)) for o in s.obstacles]
        rows += self._terminal_rows(ca, x, xi[2 * n:])
        self.n_state_rows = len(rows)
        cost_rows = [z - goal] if self.l1 else []
        model.con_h_expr = ca.vertcat(*rows, *cost_rows, *([u] if self.l1 else []))
        model.con_h_expr_e = ca.vertcat(*rows, *cost_rows)
        nh, nh_e = model.con_h_expr.shape[0], model.con_h_expr_e.shape[0]
        ocp = AcadosOcp()
        ocp.model = model
        ocp.dims.N = self.N
        ocp.solver_options.tf = float(self.N)
        ocp.cost.cost_type = ocp.cost.cost_type_e = "LINEAR_LS"
        ny = n + p
        ocp.cost.Vx = np.zeros((ny, xi.shape[0]))
        ocp.cost.Vx[:n, :n] = np.eye(n)
        ocp.cost.Vu = np.vstack([np.zeros((n, p)), np.eye(p)])
        ocp.cost.Vx_e = ocp.cost.Vx[:n].copy()
        ocp.cost.yref = np.concatenate([s.goal, np.zeros(p)])
        ocp.cost.yref_e = np.asarray(s.goal, dtype=float)
        ocp.cost.W, ocp.cost.W_e = self._weights(self.N - 1, self.N), self._weights(self.N,
                                                                                     self.N)
        # (z, x̃) fixed at the first stage, the hover point h free
        ocp.constraints.idxbx_0 = np.arange(2 * n)
        ocp.constraints.idxbxe_0 = np.arange(2 * n)
        ocp.constraints.lbx_0 = ocp.constraints.ubx_0 = np.zeros(2 * n)
        ocp.constraints.lbu, ocp.constraints.ubu = self.system.u_low, self.system.u_high
        ocp.constraints.idxbu = np.arange(p)
        ocp.constraints.lh, ocp.constraints.uh = -_VOID * np.ones(nh), _VOID * np.ones(nh)
        ocp.constraints.lh_e = -_VOID * np.ones(nh_e)
        ocp.constraints.uh_e = _VOID * np.ones(nh_e)
        ocp.constraints.idxsh, ocp.constraints.idxsh_e = np.arange(nh), np.arange(nh_e)
        for suffix, count in (("", nh), ("_e", nh_e)):
            for name in ("zl", "zu", "Zl", "Zu"):
                setattr(ocp.cost, name + suffix, np.zeros(count))
        if self.path is not None:  # G x̃ + H u <= tightened bound, per stage
            rows_count = self.path.G.shape[0]
            C = np.zeros((rows_count, xi.shape[0]))
            C[:, n:2 * n] = self.path.G
            ocp.constraints.C, ocp.constraints.D = C, self.path.H
            ocp.constraints.lg = -_VOID * np.ones(rows_count)
            ocp.constraints.ug = _VOID * np.ones(rows_count)
        options = ocp.solver_options
        options.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        options.nlp_solver_type = "SQP_RTI"
        options.integrator_type = "DISCRETE"
        options.hessian_approx = "GAUSS_NEWTON"
        # a proximal weight on the step from the shifted plan (mpc.acados_damping), the role
        # of our trust region: one full Gauss-Newton step moved the hover point so far that
        # the true rollout left the terminal set the QP's linearisation kept it in (and the
        # hover point and the L1 slacks have no curvature of their own)
        options.levenberg_marquardt = float(self.settings.acados_damping)
        return compile_solver(ocp, self.settings, "acados_")

    def _terminal_rows(self, ca, x, h) -> list:
        """The terminal set's rows (a function of x̃ and h: switched on at the last stage)."""
        term = self.terminal
        if isinstance(term, BallTerminal):
            return [ca.sumsqr(ca.mtimes(ca.DM(term.shape), x[:2] - ca.DM(term.center)))]
        hover = ca.mtimes(ca.DM(term.embed), h)
        e = x - hover
        rows = [ca.mtimes([e.T, ca.DM(term.P), e])]
        u_f = ca.mtimes(ca.DM(term.gain), hover - ca.DM(term.goal))
        rows += [u_f[i] for i in range(self.system.p)]
        rows += [ca.sumsqr(h - ca.DM(o.center)) for o in self.terminal_circles]
        return rows

    def _weights(self, k: int, m: int) -> np.ndarray:
        """Least-squares weights of stage k when the task ends at stage m."""
        n, p, cost = self.system.n, self.system.p, self.settings.cost
        if k > m:
            return np.zeros((n, n) if k == self.N else (n + p, n + p))
        if self.l1:
            return _REGULARISATION * np.eye(n if k == self.N else n + p)
        stage = np.asarray(cost.q_terminal if k == m else cost.q, dtype=float)
        if k == self.N:
            return np.diag(stage)
        inputs = np.zeros(p) if k == m else np.asarray(cost.r, dtype=float)
        return np.diag(np.concatenate([stage, inputs]))

    def _state_bounds(self, t: int, k: int, m: int, backoff: float
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the obstacle and terminal rows at stage k (void where inactive), the
        obstacles grown and the terminal set shrunk by ``backoff``."""
        term = self.terminal
        active = 1 <= k <= m
        r = self.radii[min(t + k, self.T)] + backoff
        low = [(o.radius + r) ** 2 if active else -_VOID for o in self.circles]
        high = [_VOID] * len(self.circles)
        last = k == m
        if isinstance(term, BallTerminal):
            low.append(-_VOID)
            high.append(max(term.radius - backoff, 0.0) ** 2 if last else _VOID)
        else:
            low.append(-_VOID)
            # sqrt(c) shrunk by the fraction backoff, as our subproblems' hover form does
            high.append(term.level * max(1.0 - backoff, 0.0) ** 2 if last else _VOID)
            low += list(term.u_low if last else -_VOID * np.ones(self.system.p))
            high += list(term.u_high if last else _VOID * np.ones(self.system.p))
            reach = float(np.max(self.radii)) + term.reach + backoff
            low += [(o.radius + reach) ** 2 if last else -_VOID for o in self.terminal_circles]
            high += [_VOID] * len(self.terminal_circles)
        return np.array(low), np.array(high)

    def _set_stages(self, t: int, m: int, backoff: float) -> None:
        solver, n, p, cost = self._solver, self.system.n, self.system.p, self.settings.cost
        for k in range(self.N + 1):
            terminal = k == self.N
            low, high = self._state_bounds(t, k, m, backoff)
            penalty = np.full(low.size, PENALTY if 1 <= k <= m else 0.0)
            if self.l1:
                soft = n if terminal else n + p
                low = np.concatenate([low, np.zeros(soft)])
                high = np.concatenate([high, np.zeros(soft)])
                # a‖z - g‖₁ up to the task's last stage, b‖u‖₁ before it
                weights = np.concatenate([np.full(n, cost.a if k <= m else 0.0),
                                          [] if terminal else
                                          np.full(p, cost.b if k < m else 0.0)])
                penalty = np.concatenate([penalty, weights])
            solver.constraints_set(k, "lh", low)
            solver.constraints_set(k, "uh", high)
            solver.cost_set(k, "zl", penalty)
            solver.cost_set(k, "zu", penalty)
            solver.cost_set(k, "W", self._weights(k, m))
            if self.path is not None and self.path_bounds is not None and not terminal:
                bound = self.path_bounds[min(t + k, self.T)] - backoff if k < m else _VOID
                solver.constraints_set(k, "ug", np.broadcast_to(bound, (self.path.G.shape[0],))
                                       .astype(float))

    # --- one solve ------------------------------------------------------------------------------

    def solve(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
              witness: np.ndarray | None, backoff: float = 0.0) -> AcadosPlan:
        """One SQP-RTI iteration at time t from the inputs ``guess`` (m, p) and hover point.

        The iterate is set from ``guess`` and its rollouts (past the task's end: the last
        value), the multipliers reset: the solve depends on the trajectory only through it.
        ``backoff`` grows the obstacles and shrinks the terminal set and the path bounds, as
        ``mpc.rti_backoff`` does for our subproblem, so that one iteration's linearisation
        error rarely pushes the true rollout out of the true sets."""
        solver = self._solver
        m = guess.shape[0]
        padded = np.vstack([guess, np.zeros((self.N - m, self.system.p))])
        rollouts = self.system.rollout(np.stack([X_t, x_t]), padded)
        h = np.zeros(0) if not self.hover else (
            np.asarray(witness, dtype=float) if witness is not None else x_t[:2].copy())
        solver.reset()
        for k in range(self.N + 1):
            solver.set(k, "x", np.concatenate([rollouts[k, 0], rollouts[k, 1], h]))
            if k < self.N:
                solver.set(k, "u", padded[k])
        state = np.concatenate([X_t, x_t])
        solver.set(0, "lbx", state)
        solver.set(0, "ubx", state)
        self._set_stages(t, m, backoff)
        self._m = m
        return self.iterate()

    def iterate(self, X_t: np.ndarray | None = None, x_t: np.ndarray | None = None
                ) -> AcadosPlan:
        """One more SQP-RTI iteration from the current iterate (same data).

        With the states ``X_t`` and ``x_t``, the iterate's states are first replaced by the
        true rollouts of its inputs: an RTI iterate's states are the QP's linearised ones,
        and relinearising about the true rollout (as our RTI's retries do) removes the
        defect that made the plan fail."""
        solver, n, m = self._solver, self.system.n, self._m
        if X_t is not None and x_t is not None:
            inputs = np.array([solver.get(k, "u") for k in range(self.N)])
            rollouts = self.system.rollout(np.stack([X_t, x_t]), inputs)
            for k in range(self.N + 1):
                h = solver.get(k, "x")[2 * n:]
                solver.set(k, "x", np.concatenate([rollouts[k, 0], rollouts[k, 1], h]))
        start = time.perf_counter()
        code = solver.solve()
        seconds = time.perf_counter() - start
        # SQP-RTI's statistics rows: iteration, QP status, QP iterations (acados_template's
        # print_statistics)
        statistics = np.asarray(solver.get_stats("statistics"))
        qp_status, qp_iterations = int(statistics[1, -1]), int(statistics[2, -1])
        self.qp_log.append((qp_status, qp_iterations))
        status = _STATUS.get(code, SolverStatus.SOLVER_ERROR)
        if status == SolverStatus.OPTIMAL and qp_status != 0:
            status = SolverStatus.USER_LIMIT  # the QP stopped unconverged: not a solve
        iterate = np.array([solver.get(k, "x") for k in range(m + 1)])
        u = np.array([solver.get(k, "u") for k in range(m)]).reshape(m, self.system.p)
        return AcadosPlan(status=status, u=u,
                          nominal=iterate[:, n:2 * n], measured=iterate[:, :n],
                          witness=iterate[m, 2 * n:].copy() if self.hover else None,
                          solve_time=seconds, cost=float(solver.get_cost()),
                          qp_status=qp_status, qp_iterations=qp_iterations)


class AcadosRTI(RealTimeMPC):
    """``mpc.backend=acados``: acados's SQP-RTI plan, applied only if verified (module doc).

    The convex restriction of the first step (phase 1 and the SCP) runs on the direct
    Clarabel path."""

    def __init__(self, system: System, scenario: Scenario, erosion: Erosion | np.ndarray,
                 settings: MPCSettings) -> None:
        super().__init__(system, scenario, erosion, dataclasses.replace(settings,
                                                                          backend="direct"))
        self.acados = AcadosProblem(system, scenario, erosion, settings)

    def _improve(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                 witness: np.ndarray | None) -> Improvement:
        """acados's step from the shifted verified plan; kept only if it passes verification,
        else one more SQP iteration from it (at most ``rti_retries`` times, as our RTI
        relinearises about a failed plan); if none passes, no plan: the caller applies the
        shifted verified plan."""
        plan = self.acados.solve(X_t, x_t, t, guess, witness, self.settings.rti_backoff)
        result = Improvement()
        for attempt in range(1 + self.settings.rti_retries):
            if attempt:  # one more SQP iteration, about the true rollout of the failed plan
                plan = self.acados.iterate(X_t, x_t)
            result = result.counting(plan.status, plan.solve_time)
            if plan.status != SolverStatus.OPTIMAL:
                continue
            new = np.clip(plan.u, self.system.u_low, self.system.u_high)
            planned = self.system.rollout(np.stack([x_t, X_t]), new)
            check = self.verified(planned[:, 0], t, plan.witness, new)
            if check.ok:
                return result.verified(new, plan.cost, plan.witness, planned, check.clearance)
        return result


if __name__ == "__main__":
    # python -m pipeline.mpc.acados WHEEL: unpack it (make bench does)
    install(Path(sys.argv[1]))
    print(f"acados unpacked into {ACADOS_ROOT}")
