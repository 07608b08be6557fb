"""The set-erosion MPC: protocols, settings, the SCP controller and its convex backends.

- :mod:`~pipeline.mpc.base`: the :class:`Controller` and :class:`Restriction` protocols,
  statuses, and the named data passed across them;
- :mod:`~pipeline.mpc.settings`: :class:`MPCSettings` and :class:`CostSpec`;
- :mod:`~pipeline.mpc.scp`: :class:`SetErosionMPC`, SCP over the convex restriction
  (``mpc.scheme=scp``), and :mod:`~pipeline.mpc.rti`: :class:`RealTimeMPC`, one verified
  subproblem per step (``mpc.scheme=rti``);
- :mod:`~pipeline.mpc.stabiliser`: :class:`StabiliserOnly`, the u = 0 comparison;
- :mod:`~pipeline.mpc.cvxpy_restriction` (DPP reference) and :mod:`~pipeline.mpc.direct`
  with :mod:`~pipeline.mpc.conic` (Clarabel, laid out by hand): the two backends;
- :mod:`~pipeline.mpc.terminal_forms`: how each terminal set is written into them;
- :mod:`~pipeline.mpc.acados`: :class:`AcadosRTI`, acados's SQP-RTI on the eroded problem,
  its plans applied only when verified (``mpc.backend=acados``).
"""

from pipeline.mpc.acados import AcadosRTI
from pipeline.mpc.base import (
    Controller,
    Restriction,
    RestrictionSpec,
    Solution,
    SolverStatus,
    StepResult,
    StepStatus,
    SubproblemData,
)
from pipeline.mpc.rti import RealTimeMPC
from pipeline.mpc.scp import BACKENDS, SetErosionMPC
from pipeline.mpc.settings import CostSpec, MPCSettings
from pipeline.mpc.stabiliser import StabiliserOnly

#: The MPC's schemes by the name ``mpc.scheme`` gives.
SCHEMES: dict[str, type[SetErosionMPC]] = {"scp": SetErosionMPC, "rti": RealTimeMPC}
#: Every ``mpc.backend``: the convex restrictions', and acados (a whole NMPC, verified).
ALL_BACKENDS = (*BACKENDS, "acados")


def controller_class(settings: MPCSettings) -> type[SetErosionMPC]:
    """The controller of ``settings``: its scheme's, or acados's for ``backend=acados``."""
    if settings.backend == "acados":
        return AcadosRTI
    return SCHEMES[settings.scheme]


__all__ = ["ALL_BACKENDS", "BACKENDS", "SCHEMES", "AcadosRTI", "Controller", "CostSpec",
           "MPCSettings", "RealTimeMPC", "Restriction", "RestrictionSpec", "SetErosionMPC",
           "Solution", "SolverStatus", "StabiliserOnly", "StepResult", "StepStatus",
           "SubproblemData", "controller_class"]
