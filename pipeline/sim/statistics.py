"""Statistics of simulated outcomes: binomial confidence intervals and tube coverage."""

from __future__ import annotations

import numpy as np
from scipy.stats import binomtest

__all__ = ["clopper_pearson", "tube_coverage"]


def clopper_pearson(successes: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """Exact two-sided Clopper-Pearson interval for a binomial proportion.

    ``scipy.stats.binomtest(...).proportion_ci(method="exact")``, with the argument checks
    stated in our terms.

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``, ``trials >= 1``.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    (low, high) : tuple of float
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}, "
                         f"{trials}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    interval = binomtest(int(successes), int(trials)).proportion_ci(confidence_level=level,
                                                                    method="exact")
    return float(interval.low), float(interval.high)


def tube_coverage(norms: np.ndarray, radii: np.ndarray) -> tuple[int, np.ndarray]:
    """How often simulated errors stay in a tube.

    Parameters
    ----------
    norms : numpy.ndarray
        ``‖X_t - x_t‖``, shape ``(N, T + 1)``.
    radii : numpy.ndarray
        Tube radii, shape ``(T + 1,)``.

    Returns
    -------
    inside_all : int
        Number of trajectories with ``‖e_t‖ <= r_t`` for every t (trajectory-level).
    inside_per_t : numpy.ndarray
        For each t, the number of trajectories with ``‖e_t‖ <= r_t`` (per-time level).
    """
    inside = norms <= radii
    return int(np.sum(np.all(inside, axis=1))), np.sum(inside, axis=0)
