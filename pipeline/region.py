"""A region the task can live in: grow a box around the stabiliser's path until a certified
metric's L_M reaches a target (``experiment=certify +certify.grow=true`` reports it,
``system.lipschitz_region: auto`` runs on it).

The box starts as the smallest one holding the stabiliser's noise-free path from x0 over the
run's horizon and the goal, and grows by the margins of :data:`GROWTH` (in units of the
path's extent per coordinate). At each margin a metric is fitted on sampled Jacobians
(cheap, and no proof); the growth stops at the first margin whose fit reaches the target.
The two largest margins below it are then certified (:func:`pipeline.synthesis.
certified_metric`), largest first, and the first whose certified L_M is below the target is
the region. Only that certificate is a proof; the run that uses the region certifies its own
metric on it again, with its own settings.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline import certify, synthesis
from pipeline.errors import ParameterError
from pipeline.metric import contraction_metric, sample_jacobians
from pipeline.systems import System

__all__ = ["GROWTH", "GrownRegion", "grow_region", "grown_line"]

#: Margins tried around the stabiliser's path, in units of the path's extent per coordinate
GROWTH = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0)


@dataclass(frozen=True)
class GrownRegion:
    """The largest box of :data:`GROWTH` around the stabiliser's path whose L_M is certified
    below the target, or None (``low``) when even the path's own box is not."""

    low: np.ndarray | None
    high: np.ndarray | None
    margin: float | None
    certified: float | None
    condition: float | None
    tried: tuple[tuple[float, float], ...]
    """(margin, the sampled fit's L_M) of every box tried"""
    seconds: float


def _path_box(system: System, x0: Sequence[float], T: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    goal = np.asarray(getattr(system, "goal", np.zeros(system.n)), dtype=float)
    path = system.rollout(np.asarray(x0, dtype=float), np.zeros((T, system.p)))[:, 0]
    points = np.vstack([path, goal[None, :]])
    low, high = points.min(axis=0), points.max(axis=0)
    extent = high - low
    # a coordinate the path does not move in still gets a tenth of the widest one
    unit = np.maximum(extent, 0.1 * max(float(extent.max()), 1e-3))
    return low, high, unit


def grow_region(system: System, x0: Sequence[float], T: int, target: float, kappa: float,
                settings: certify.CertificateSettings | None = None, seed: int = 0,
                progress: Callable[[str], None] = synthesis.print_progress) -> GrownRegion:
    """Grow a box around the stabiliser's noise-free path from ``x0`` (``T`` steps) and the
    goal while a metric (cond(M) <= ``kappa``) fitted on sampled Jacobians keeps L_M below
    ``target``; then certify the largest such box, stepping back while its certificate is
    not below the target (module docstring)."""
    start = time.perf_counter()
    low, high, unit = _path_box(system, x0, T)
    tried: list[tuple[float, float]] = []
    below: list[float] = []
    for margin in GROWTH:
        box_low, box_high = low - margin * unit, high + margin * unit
        fitted = contraction_metric(sample_jacobians(system, box_low.tolist(),
                                                     box_high.tolist(), 150, seed),
                                    max_condition=kappa, tol=1e-3).L
        tried.append((margin, fitted))
        progress(f"  grow: margin {margin:g} of the path's extent, sampled L_M {fitted:.6g}")
        if fitted >= target:
            break
        below.append(margin)
    settings = dataclasses.replace(settings or certify.CertificateSettings(), budget=5000)
    for margin in reversed(below[-2:]):
        box_low, box_high = low - margin * unit, high + margin * unit
        try:
            euclidean = certify.certify_system(system, box_low.tolist(), box_high.tolist(),
                                               field="certify", settings=settings)
            result = synthesis.certified_metric(
                system, box_low.tolist(), box_high.tolist(), euclidean.worst_members,
                kappa=kappa, settings=settings, field="certify", rounds=3, progress=progress)
        except ParameterError as error:
            progress(f"  grow: margin {margin:g} refused: {error}")
            continue
        if result.metric.L < target:
            return GrownRegion(low=box_low, high=box_high, margin=margin,
                               certified=result.metric.L, condition=result.metric.condition,
                               tried=tuple(tried), seconds=time.perf_counter() - start)
    return GrownRegion(low=None, high=None, margin=None, certified=None, condition=None,
                       tried=tuple(tried), seconds=time.perf_counter() - start)


def grown_line(grown: GrownRegion, target: float) -> str:
    """One line: the grown box to put in ``system.lipschitz_region``, or why there is none."""
    sampled = ", ".join(f"{m:g}: {value:.4g}" for m, value in grown.tried)
    if grown.low is None or grown.high is None:
        return (f"grown region: none below L_M {target:g}: even the box of the stabiliser's "
                f"path from x0 is not certified there (sampled L_M by margin: {sampled}; "
                f"{grown.seconds:.0f} s)")
    low = ", ".join(f"{v:.4g}" for v in grown.low)
    high = ", ".join(f"{v:.4g}" for v in grown.high)
    return (f"grown region (L_M target {target:g}): the stabiliser's path from x0 plus "
            f"{grown.margin:g} of its extent, certified L_M {grown.certified:.6g} "
            f"(cond(M) = {grown.condition:.3g}; sampled L_M by margin: {sampled}; "
            f"{grown.seconds:.0f} s): system.lipschitz_region: {{low: [{low}], "
            f"high: [{high}]}}")
