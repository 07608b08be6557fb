"""The certified contraction bounds of the declared systems, one row per system and norm.

Each row certifies ``sup ‖S ∂f/∂x S⁻¹‖₂`` on a box with :mod:`pipeline.certify` (S = I:
``lipschitz: certified`` on the system's Lipschitz region; S = M^½: the metric that
``bound=liu_certified`` selects on its box) and sets it beside the largest value over
10⁵ random points of the box (and every vertex of U), the certificate's own sampled value,
the sub-boxes it took and its time. A system the certificate cannot bound gets its one-line
reason instead.

``python -m pipeline.report.certificates --out results/certificates.md`` (``make
certificates``) writes the markdown table that docs/bounds.md shows.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import assemble, certify, config
from pipeline.compose import compose_raw
from pipeline.errors import ParameterError
from pipeline.systems import System

__all__ = ["ROWS", "Row", "main", "markdown", "measure"]


@dataclass(frozen=True)
class Row:
    """One certificate to measure: a label, the run's overrides, and the norm."""

    label: str
    overrides: tuple[str, ...]
    #: ``euclidean``: L on the Lipschitz region; ``metric``: the liu_certified metric's L_M
    norm: str


ROWS = (
    Row("quadrotor_declared", ("system=quadrotor_declared",), "euclidean"),
    Row("quadrotor_declared, certified box", ("scenario=quadrotor_certified",
                                              "system=quadrotor_declared"), "metric"),
    Row("drag_hovercraft", ("system=drag_hovercraft",), "euclidean"),
    Row("drag_hovercraft, gap", ("scenario=drag_hovercraft_certified",), "metric"),
    Row("saturated_double_integrator", ("system=saturated_double_integrator",), "euclidean"),
    Row("cartpole", ("system=cartpole",), "euclidean"),
    Row("cartpole, speed limit", ("scenario=cartpole_certified",), "metric"),
    Row("unicycle_declared (Aicardi)", ("system=unicycle_declared",), "euclidean"),
)


def sampled_maximum(system: System, low: np.ndarray, high: np.ndarray,
                    factor: np.ndarray | None, samples: int = 100_000, seed: int = 0) -> float:
    """max ‖S J S⁻¹‖₂ over random states of the box, each at a random input and at every
    vertex of U (unbounded coordinates, which the Jacobian ignores, drawn from [-1, 1])."""
    rng = np.random.default_rng(seed)
    lo, hi = np.where(np.isfinite(low), low, -1.0), np.where(np.isfinite(high), high, 1.0)
    states = rng.uniform(lo, hi, (samples, system.n))
    inputs = np.concatenate([rng.uniform(system.u_low, system.u_high, (samples, 1, system.p)),
                             np.broadcast_to(system.input_vertices(),
                                             (samples, *system.input_vertices().shape))], axis=1)
    S = np.eye(system.n) if factor is None else factor
    best = -np.inf
    for k in range(inputs.shape[1]):
        jac = system.jac_x(states, inputs[:, k])
        best = max(best, float(np.linalg.norm(S @ jac @ np.linalg.inv(S), ord=2,
                                              axis=(-2, -1)).max()))
    return best


def measure(row: Row) -> dict[str, object]:
    """The row's certificate, sampled maximum and cost (or why it cannot be certified)."""
    cfg = config.parse(compose_raw(*row.overrides))
    system = assemble.build_system(cfg.system)
    factor: np.ndarray | None = None
    low: Any = cfg.system.lipschitz_low
    high: Any = cfg.system.lipschitz_high
    settings = cfg.certificate
    result: dict[str, Any] = {"system": row.label, "norm": "Euclidean L"}
    try:
        if row.norm == "metric":
            model = assemble.build_model(cfg)
            if model.tube.region is None or model.metric is None:
                raise ValueError(f"{row.label}: the metric tube carries no region or metric")
            low, high = model.tube.region
            w, v = np.linalg.eigh(model.metric.M)
            factor = (v * np.sqrt(w)) @ v.T
            settings = cfg.bound.options["certificate"]
            result["norm"] = f"L_M (cond(M) = {model.metric.condition:.3g})"
        start = time.perf_counter()
        certificate = certify.certify_system(system, low, high, field="box",
                                             settings=settings, factor=factor)
        seconds = time.perf_counter() - start
    except ParameterError as error:
        result["reason"] = str(error).split(": allowed a box the certificate can bound for ")[-1]
        return result
    result.update(
        sampled=sampled_maximum(system, np.asarray(low, float), np.asarray(high, float), factor),
        certified=certificate.L, own_sample=certificate.sampled, boxes=certificate.boxes,
        vertices=certificate.vertices, branched=", ".join(certificate.branched) or "none",
        converged=certificate.converged, seconds=seconds,
        box=box_text(system.state_names, np.asarray(low, float), np.asarray(high, float)))
    return result


def box_text(names: tuple[str, ...], low: np.ndarray, high: np.ndarray) -> str:
    """The box's bounded coordinates, ``name ∈ [low, high]`` (unbounded ones left out)."""
    parts = [f"{name} ∈ [{lo:g}, {hi:g}]" for name, lo, hi in zip(names, low, high, strict=True)
             if np.isfinite(lo) or np.isfinite(hi)]
    return ", ".join(parts) or "unbounded"


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table (rows that could not be certified are listed beneath it with the reason)."""
    lines = ["| system | norm | sampled max (10⁵ points) | certified | gap to its own sample | "
             "sub-boxes × vertices | branched on | seconds | box |",
             "|---|---|---|---|---|---|---|---|---|"]
    refused = []
    for r in rows:
        if "reason" in r:
            refused.append(f"- **{r['system']}**: not certified. {r['reason']}")
            continue
        gap = f"{r['certified'] - r['own_sample']:.2g}" + ("" if r["converged"] else
                                                            " (budget spent)")
        lines.append(f"| {r['system']} | {r['norm']} | {r['sampled']:.9f} | "
                     f"{r['certified']:.9f} | {gap} | {r['boxes']} × {r['vertices']} | "
                     f"{r['branched']} | {r['seconds']:.2f} | {r['box']} |")
    return "\n".join(lines + (["", *refused] if refused else [])) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Measure every row of :data:`ROWS` and write the markdown table to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    table = markdown([measure(row) for row in ROWS])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table)
    print(table, end="")


if __name__ == "__main__":
    main()
