"""A contraction metric certified on a box: fit, certify, cut with the certificate's worst
members, refit (``bound=liu_certified`` on a declared system).

Why it converges where a fit on sampled points does not
-------------------------------------------------------
For a fixed metric M = SᵀS, ``‖S J S⁻¹‖₂ <= λ`` is ``Jᵀ M J ⪯ λ² M``, which by a Schur
complement is the linear matrix inequality ``[[λ² M, Jᵀ M], [M J, M]] ⪰ 0`` in J. It holds on
the convex hull of any matrices it holds at. The certificate (:mod:`pipeline.certify`) bounds
each sub-box's interval Jacobian by its value at the vertices of its weightiest entries plus a
norm-bound term for the rest, and it returns, for the sub-boxes where its bound is largest,
the vertex matrix where that bound peaks (:attr:`pipeline.certify.Certificate.worst_members`).
Those matrices are what the metric must contract for the certificate to come down, so each
round adds them to the fit (a convex problem: bisection on λ over LMI feasibility,
:func:`pipeline.metric.contraction_metric`) and certifies the new metric. A fit on the
centres of sub-boxes only (the previous scheme) contracts points and leaves the certificate
above the target wherever the Jacobian spreads inside a sub-box.

What is proved is only the final certificate: ``L_M`` is a rigorous upper bound on
``sup ‖M^½ ∂f/∂x M^-½‖₂`` over the box and all of U (outward rounding, the pieces of a
non-smooth f, and the continuity check of :mod:`pipeline.certify`). The fits choose M; they
prove nothing, so they may use any matrices at all.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from pipeline import certify
from pipeline.metric import Metric, contraction_metric
from pipeline.shaped import symmetric_root
from pipeline.systems import System

__all__ = ["Round", "Synthesis", "certified_metric", "print_progress"]


@dataclass(frozen=True)
class Round:
    """One fit and its certificate."""

    fitted: float
    """the fit's L over its matrices (a lower bound for this κ's best certified L_M)"""
    certified: float
    """the certificate's L_M on the box"""
    matrices: int
    """matrices the fit contracted"""
    boxes: int
    seconds: float


@dataclass(frozen=True)
class Synthesis:
    """The best certified metric of the rounds, its certificate and the rounds' history."""

    metric: Metric
    """with ``L`` the certified L_M"""
    certificate: certify.Certificate
    rounds: tuple[Round, ...]
    seconds: float

    def summary(self) -> str:
        """One line: κ, the certified and the fitted value, the rounds, the time."""
        last = self.rounds[-1]
        return (f"κ <= {self.metric.max_condition:g}: L_M certified {self.metric.L:.6g} "
                f"(fit {last.fitted:.6g}, cond(M) = {self.metric.condition:.3g}) after "
                f"{len(self.rounds)} round(s), {self.seconds:.1f} s")


def print_progress(message: str) -> None:
    """Progress on stderr, beside the Monte Carlo's bar."""
    print(message, file=sys.stderr, flush=True)


def certified_metric(system: System, low: Sequence[float | None],
                     high: Sequence[float | None], start: np.ndarray, *, kappa: float,
                     settings: certify.CertificateSettings, field: str, rounds: int = 4,
                     added: int = 40, fit_tol: float = 1e-3,
                     progress: Callable[[str], None] | None = None) -> Synthesis:
    """Fit a metric under ``cond(M) <= kappa``, certify it, cut and refit ``rounds`` times.

    Parameters
    ----------
    system : System
        A declared system (:func:`pipeline.certify.supports`).
    low, high : the state box (None: unbounded, where ∂f/∂x ignores the coordinate)
    start : (N, n, n) array
        The first fit's matrices (the Euclidean certificate's worst members, the goal's
        Jacobian).
    kappa : float
        The cap on cond(M).
    settings : CertificateSettings
        Each round's certificate.
    field : str
        The config field the box came from (named in errors).
    rounds : int
        Refits at most (stops early once the certificate is within ``10 settings.tol`` of
        its fit, or a round no longer lowers it).
    added : int
        Worst members added per round.
    fit_tol : float
        The fit's bisection tolerance on λ.
    progress : callable, optional
        Called with one line per round.

    Returns
    -------
    Synthesis
        The round with the smallest certified L_M.
    """
    began = time.perf_counter()
    fit = np.asarray(start, dtype=float)
    history: list[Round] = []
    best: tuple[Metric, certify.Certificate] | None = None
    for round_ in range(rounds + 1):
        clock = time.perf_counter()
        metric = contraction_metric(fit, max_condition=kappa, tol=fit_tol)
        certificate = certify.certify_system(system, low, high, field=field,
                                             settings=settings,
                                             factor=symmetric_root(metric.M))
        history.append(Round(fitted=metric.L, certified=certificate.L, matrices=fit.shape[0],
                             boxes=certificate.boxes,
                             seconds=time.perf_counter() - clock))
        if progress is not None:
            progress(f"  metric κ <= {kappa:g}, round {round_ + 1}: fit {metric.L:.6g} on "
                     f"{fit.shape[0]} matrices, certified {certificate.L:.6g} "
                     f"({certificate.boxes} sub-boxes, {history[-1].seconds:.1f} s)")
        improved = best is None or certificate.L < best[1].L
        if improved:
            best = (metric, certificate)
        if certificate.L - metric.L <= 10 * settings.tol or not improved:
            break
        fit = np.concatenate([fit, certificate.worst_members[:added]])
    assert best is not None
    metric, certificate = best
    return Synthesis(metric=replace(metric, L=certificate.L), certificate=certificate,
                     rounds=tuple(history), seconds=time.perf_counter() - began)
