"""The certificate task (``experiment=certify``): a system's certified constants in one table.

One row for the Euclidean L on ``system.lipschitz_region`` (``lipschitz: certified``) and one
for the L_M of the metric ``bound=liu_certified`` synthesises on its box: the certified
value, the largest value seen at a point, the gap, the sub-boxes, the seconds, the region
and the sub-box where the bound is largest (where a tighter certificate must look, or
where the region should shrink). A system the certificate cannot bound gets its one-line
reason in its row.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline import certify, synthesis
from pipeline.assemble import build_model, build_system
from pipeline.config import RunConfig
from pipeline.errors import ParameterError
from pipeline.metric import contraction_metric, sample_jacobians

__all__ = ["GrownRegion", "certificate_markdown", "certificate_table", "describe_box",
           "grow_region", "grown_line"]

#: Margins tried around the stabiliser's path, in units of the path's extent per coordinate
GROWTH = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0)


def describe_box(names: tuple[str, ...], low: Any, high: Any, *, widths_only: bool = False
                 ) -> str:
    """``name ∈ [low, high]`` for the bounded coordinates (unbounded ones left out; with
    ``widths_only``, the fixed ones too: a sub-box's coordinates at a vertex or ignored)."""
    parts = [f"{name} ∈ [{lo:.4g}, {hi:.4g}]" for name, lo, hi in
             zip(names, np.asarray(low, float), np.asarray(high, float), strict=True)
             if (np.isfinite(lo) or np.isfinite(hi)) and not (widths_only and lo == hi)]
    return ", ".join(parts) or "unbounded"


def _euclidean_row(cfg: RunConfig) -> dict[str, Any]:
    system = build_system(cfg.system)
    names = (*system.state_names, *system.input_names)
    row: dict[str, Any] = {"constant": "Euclidean L",
                           "region": describe_box(system.state_names, cfg.system.lipschitz_low,
                                                  cfg.system.lipschitz_high)}
    start = time.perf_counter()
    try:
        result = certify.certify_system(system, cfg.system.lipschitz_low,
                                        cfg.system.lipschitz_high,
                                        field="system.lipschitz_region",
                                        settings=cfg.certificate)
    except ParameterError as error:
        return {**row, "refused": str(error), "seconds": time.perf_counter() - start}
    return {**row, "certified": result.L, "sampled": result.sampled, "gap": result.gap,
            "sub_boxes": result.boxes, "converged": result.converged,
            "seconds": time.perf_counter() - start,
            "worst_sub_box": describe_box(names, result.worst_low[0], result.worst_high[0],
                                          widths_only=True)}


def _metric_row(cfg: RunConfig) -> dict[str, Any]:
    row: dict[str, Any] = {"constant": "L_M (bound=liu_certified)"}
    start = time.perf_counter()
    try:
        model = build_model(cfg)
    except ParameterError as error:
        return {**row, "refused": str(error), "seconds": time.perf_counter() - start}
    params, metric = model.tube.params, model.metric
    names = (*model.system.state_names, *model.system.input_names)
    region = model.tube.region
    worst = params.get("certificate_worst")
    return {**row, "constant": f"L_M (cond(M) = {metric.condition:.3g})" if metric else
            row["constant"],
            "certified": model.L, "sampled": params.get("certificate_sampled"),
            "gap": (model.L - params["certificate_sampled"]
                    if params.get("certificate_sampled") is not None else None),
            "sub_boxes": params.get("certificate_boxes"),
            "converged": params.get("certificate_converged"),
            "seconds": time.perf_counter() - start,
            "region": ("" if region is None else
                       describe_box(model.system.state_names, *region)),
            "worst_sub_box": ("stored certificate: not kept" if worst is None else
                              describe_box(names, *worst, widths_only=True))}


def certificate_table(cfg: RunConfig) -> pd.DataFrame:
    """The two rows (module doc), certified from nothing (the metric's store aside)."""
    return pd.DataFrame([_euclidean_row(cfg), _metric_row(cfg)])


def certificate_markdown(table: pd.DataFrame) -> str:
    """The table as markdown (a refused row gives its reason in the value's place)."""
    lines = ["| constant | certified | sampled | gap | sub-boxes | seconds | region | "
             "largest bound on |", "|---|---|---|---|---|---|---|---|"]
    for _, row in table.iterrows():
        if isinstance(row.get("refused"), str):
            lines.append(f"| {row['constant']} | refused: {row['refused']} | | | | "
                         f"{row['seconds']:.1f} | {row.get('region', '')} | |")
            continue
        gap = f"{row['gap']:.2g}" + ("" if row["converged"] else " (budget spent)")
        lines.append(f"| {row['constant']} | {row['certified']:.9g} | {row['sampled']:.9g} | "
                     f"{gap} | {int(row['sub_boxes'])} | {row['seconds']:.1f} | {row['region']} | "
                     f"{row['worst_sub_box']} |")
    return "\n".join(lines) + "\n"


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


def _path_box(cfg: RunConfig) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
    system = build_system(cfg.system)
    x0 = np.asarray(cfg.system.x0, dtype=float)
    goal = np.asarray(getattr(system, "goal", np.zeros(system.n)), dtype=float)
    path = system.rollout(x0, np.zeros((cfg.T, system.p)))[:, 0]
    points = np.vstack([path, goal[None, :]])
    low, high = points.min(axis=0), points.max(axis=0)
    extent = high - low
    # a coordinate the path does not move in still gets a tenth of the widest one
    unit = np.maximum(extent, 0.1 * max(float(extent.max()), 1e-3))
    return system, low, high, unit


def grow_region(cfg: RunConfig, target: float, kappa: float, seed: int = 0) -> GrownRegion:
    """Grow a box around the stabiliser's noise-free path from x0 (and the goal) by the
    margins of :data:`GROWTH` while a metric fitted on sampled Jacobians keeps L_M below
    ``target``; then certify the largest such box (stepping back while its certificate is
    not below the target). Only the certificate is a proof; the fits choose the box."""
    start = time.perf_counter()
    system, low, high, unit = _path_box(cfg)
    tried: list[tuple[float, float]] = []
    below: list[float] = []
    for margin in GROWTH:
        box_low, box_high = low - margin * unit, high + margin * unit
        fitted = contraction_metric(sample_jacobians(system, box_low.tolist(),
                                                     box_high.tolist(), 150, seed),
                                    max_condition=kappa, tol=1e-3).L
        tried.append((margin, fitted))
        synthesis.print_progress(f"  grow: margin {margin:g} of the path's extent, sampled "
                                 f"L_M {fitted:.6g}")
        if fitted >= target:
            break
        below.append(margin)
    settings = dataclasses.replace(cfg.bound.options.get("certificate")
                                   or certify.CertificateSettings(), budget=5000)
    for margin in reversed(below[-2:]):
        box_low, box_high = low - margin * unit, high + margin * unit
        try:
            euclidean = certify.certify_system(system, box_low.tolist(), box_high.tolist(),
                                               field="certify", settings=settings)
            result = synthesis.certified_metric(
                system, box_low.tolist(), box_high.tolist(), euclidean.worst_members,
                kappa=kappa,
                settings=settings, field="certify", rounds=3,
                progress=synthesis.print_progress)
        except ParameterError as error:
            synthesis.print_progress(f"  grow: margin {margin:g} refused: {error}")
            continue
        if result.metric.L < target:
            return GrownRegion(low=box_low, high=box_high, margin=margin,
                               certified=result.metric.L, condition=result.metric.condition,
                               tried=tuple(tried), seconds=time.perf_counter() - start)
    return GrownRegion(low=None, high=None, margin=None, certified=None, condition=None,
                       tried=tuple(tried), seconds=time.perf_counter() - start)


def grown_line(cfg: RunConfig, grown: GrownRegion, target: float) -> str:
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
