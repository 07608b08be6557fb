"""The certificate task (``experiment=certify``): a system's certified constants in one table.

One row for the Euclidean L on ``system.lipschitz_region`` (``lipschitz: certified``) and one
for the L_M of the metric ``bound=liu_certified`` synthesises on its box: the certified
value, the largest value seen at a point, the gap, the sub-boxes, the seconds, the region
and the sub-box where the bound is largest (where a tighter certificate must look, or
where the region should shrink). A system the certificate cannot bound gets its one-line
reason in its row.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pandas as pd

from pipeline import certify
from pipeline.assemble import build_model, build_system
from pipeline.config import RunConfig
from pipeline.errors import ParameterError

__all__ = ["certificate_markdown", "certificate_table", "describe_box"]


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
