"""The set-erosion MPC: convex restriction (CVXPY, DPP) and the SCP controller around it."""

from pipeline.mpc.controller import (
    MPCSettings,
    SetErosionMPC,
    StabiliserOnly,
    StepResult,
    StepStatus,
)
from pipeline.mpc.problem import ConvexRestriction, CostSpec

__all__ = ["ConvexRestriction", "CostSpec", "MPCSettings", "SetErosionMPC", "StabiliserOnly",
           "StepResult",
           "StepStatus"]
