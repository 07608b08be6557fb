"""Coverage of a tube by measured error paths, judged by Clopper-Pearson (THEORY section 10).

Zero misses in N trajectories prove little; a tube that is wrong is caught at a δ the N can
detect. A tube at δ claims ``P(some t: ‖e_t‖ > r_t) <= δ`` (trajectory level) or
``P(‖e_t‖ > r_t) <= δ`` at each t (per time). Against N measured error paths, the claim is
**violated** when the two-sided 95% Clopper-Pearson interval of the miss rate lies wholly
above δ (for a per-time tube: at its worst t), and **consistent** otherwise. The tube holds
for any input policy shared by X and x, so the error paths of one closed loop test its tube
at every δ, not only the δ the controller eroded with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from pipeline.sim.statistics import clopper_pearson
from pipeline.tubes import Tube

__all__ = ["CHECK_DELTAS", "CoverageCheck", "check_coverage", "coverage_frame"]

#: The δ at which coverage is checked beside a run's own: misses above these are detectable
#: with N of 1000-20 000.
CHECK_DELTAS = (0.3, 0.1, 0.03)


@dataclass(frozen=True)
class CoverageCheck:
    """One tube's claim against measured error paths."""

    bound: str
    delta: float
    trajectory_level: bool
    n_trajectories: int
    #: Trajectories leaving the tube at some t (per-time tube: at its worst t).
    misses: int
    miss_rate: float
    miss_ci_low: float
    miss_ci_high: float
    #: "violated" (interval wholly above δ) or "consistent".
    verdict: str
    #: The t counted for a per-time tube (-1 for a trajectory-level one).
    worst_t: int = -1


def check_coverage(errors: np.ndarray, tube: Tube, bound: str | None = None) -> CoverageCheck:
    """Check ``tube`` against error paths ``errors`` (N, T + 1) measured in its norm.

    Raises
    ------
    ValueError
        If the paths and the tube have different horizons.
    """
    errors = np.asarray(errors, dtype=float)
    if errors.ndim != 2 or errors.shape[1] != tube.radii.shape[0]:
        raise ValueError(f"error paths of shape {errors.shape} do not fit a tube of "
                         f"{tube.radii.shape[0]} radii")
    outside = errors > tube.radii[None, :] * (1 + 1e-12)
    N = errors.shape[0]
    worst_t = -1
    if tube.trajectory_level:
        misses = int(np.sum(np.any(outside, axis=1)))
    else:
        per_t = outside.sum(axis=0)
        worst_t = int(np.argmax(per_t))
        misses = int(per_t[worst_t])
    low, high = clopper_pearson(misses, N)
    return CoverageCheck(
        bound=bound or tube.name, delta=float(tube.delta),
        trajectory_level=tube.trajectory_level, n_trajectories=N, misses=misses,
        miss_rate=misses / N, miss_ci_low=low, miss_ci_high=high,
        verdict="violated" if low > tube.delta else "consistent", worst_t=worst_t)


def coverage_frame(checks: Sequence[CoverageCheck]) -> pd.DataFrame:
    """The checks as a table (one row each)."""
    return pd.DataFrame([asdict(c) for c in checks])
