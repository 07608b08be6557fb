"""Our tubes against a peer's, on the peer's own example: ETH's ampyc segway (``make peers``).

For each δ, the largest tightening over t = 0..T of the constraints ``|x1| <= 30°`` and
``|x2| <= 45°``, in degrees, by

- **exact**: the tightest any method could be, from ``--samples`` simulated error
  trajectories (``e_{t+1} = (A + BK) e_t + w_t``): per row, the (1 - δ) quantile of
  ``max_t |e_{t,i}|`` (each constraint alone); for both rows at once, the tightest
  tightening in the per-time shape ``sqrt(Σ_t,ii)`` ampyc tightens with (the first ratio) and
  the tightest one box for all t (tighter still, the second ratio);
- **ampyc** (its own ``compute_prs``, run in its own environment, ``--ampyc PYTHON``): at
  ``p = 1 - δ`` (per time: what its SMPC uses) and ``p = 1 - δ/T`` (all t);
- **kohler**: the per-time Chebyshev bound the paper compares with, in ``shaped``'s norm;
- **ours**: ``bound=prs`` and ``bound=prs_union`` (the same sets, enclosed in the stationary
  covariance's shape), ``prs_union`` with ``rows: true`` (the box's rows by a union over rows
  and t, :class:`pipeline.prs.RowUnion`), our tube for any system, ``bound=shaped`` (the
  matrix supermartingale of :mod:`pipeline.shaped`, sound for any sub-Gaussian noise), and
  ``bound=liu_metric`` (the Liu tube in a fitted contraction metric), each through the config
  path on
  ``system=ampyc_segway``. An ellipsoid ``{eᵀ W e <= r²}`` tightens row i by ``r sqrt((W⁻¹)_ii)``.

The exact quantile is a ground truth for this linear system, not a bound; the ratios say how
far each bound is above it.

A second table runs the closed loops (``--runs`` noisy trajectories of T = 40 steps each, from
ampyc's x0 = (20°, 30°) and from (11.5°, 17.2°)): ampyc's recovery-initialisation and
indirect-feedback SMPCs at ``p = 1 - δ`` (``tests/peers/ampyc_smpc_closed_loop.py``) and our
MPC, ``scenario=ampyc_segway_smpc`` with ``bound=shaped`` at δ. It reports how many
trajectories left a constraint at some step and the mean closed-loop cost.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pipeline import assemble, config, prs
from pipeline.compose import compose_raw
from pipeline.tubes import Tube, compute

__all__ = ["Exact", "exact_quantiles", "main", "tightening"]

DELTAS = (0.1, 0.01, 0.001)
REPO = Path(__file__).resolve().parents[2]


def tightening(tube: Tube) -> np.ndarray:
    """The largest tightening over t of each coordinate row ``±x_i`` by the tube."""
    if tube.row_depths is not None:
        # the box's rows +x_i, -x_i, all of them at once: their count splits δ
        n = tube.weight.shape[0] if tube.weight is not None else 2
        rows = np.vstack([np.eye(n), -np.eye(n)])
        return np.asarray(tube.row_depths(rows), dtype=float).max(axis=0)[:n]
    reach = float(np.max(tube.radii))
    if tube.weight is None:
        return np.full(2, reach)
    return reach * np.sqrt(np.diag(np.linalg.inv(tube.weight)))


class Exact(NamedTuple):
    """Simulated (1 - δ) quantiles of the error's largest excursion over t = 1..T, per δ, as
    row tightenings."""

    per_row: dict[float, np.ndarray]
    """each row alone: the quantile of ``max_t |e_{t,i}|``"""
    box: dict[float, np.ndarray]
    """both rows at once, one box for all t: the smallest ``s h`` (h the stationary standard
    deviations) with ``|e_{t,i}| <= s h_i`` for both rows and all t"""
    per_time_shape: dict[float, np.ndarray]
    """both rows at once, in the per-time shape the peer tightens with: the smallest s with
    ``|e_{t,i}| <= s sqrt(Σ_t,ii)`` for both rows and all t, as ``s max_t sqrt(Σ_t,ii)``"""


def exact_quantiles(A: np.ndarray, covariance: np.ndarray, T: int, deltas: tuple[float, ...],
                    samples: int, seed: int) -> Exact:
    """By simulation of ``e_{t+1} = A e_t + w_t``, ``e_0 = 0``: the three references of
    :class:`Exact` (Σ_t the exact covariances of :func:`pipeline.prs.covariances`)."""
    rng = np.random.default_rng(seed)
    chol = np.linalg.cholesky(covariance)
    shape = np.sqrt(np.diag(prs.stationary_covariance(A, covariance)))
    per_time = np.sqrt(np.diagonal(prs.covariances(A, covariance, T)[1:], axis1=1, axis2=2))
    worst = np.zeros((samples, A.shape[0]))
    worst_scaled = np.zeros(samples)
    e = np.zeros((samples, A.shape[0]))
    for t in range(T):
        e = e @ A.T + rng.standard_normal(e.shape) @ chol.T
        worst = np.maximum(worst, np.abs(e))
        worst_scaled = np.maximum(worst_scaled, (np.abs(e) / per_time[t]).max(axis=1))
    joint = (worst / shape).max(axis=1)
    return Exact(per_row={d: np.quantile(worst, 1.0 - d, axis=0) for d in deltas},
                 box={d: np.quantile(joint, 1.0 - d) * shape for d in deltas},
                 per_time_shape={d: np.quantile(worst_scaled, 1.0 - d) * per_time.max(axis=0)
                                 for d in deltas})


def _ours(bound: str, delta: float) -> Tube:
    if bound == "kohler":
        return _kohler_in_shaped_norm(delta)
    name, _, option = bound.partition(" ")
    cfg = config.parse(compose_raw("system=ampyc_segway", f"bound={name}", f"delta={delta}",
                                   *([option] if option else [])))
    return assemble.build_model(cfg).tube


def _kohler_in_shaped_norm(delta: float) -> Tube:
    """The per-time Chebyshev bound the paper compares with, in ``shaped``'s norm (where A + BK
    contracts: Euclidean, ‖A + BK‖₂ = 1.387 makes it explode) with that norm's L and σ."""
    cfg = config.parse(compose_raw("system=ampyc_segway", "bound=shaped", f"delta={delta}"))
    model = assemble.build_model(cfg)
    tube = compute("kohler", L=model.L, sigma=float(model.tube.params["sigma_W"]),
                   n=model.system.n, T=cfg.T, delta=delta)
    return replace(tube, weight=model.tube.weight)


#: the closed loops' starts, radians: ampyc's own, and one our δ <= 0.1 tubes are feasible from
STARTS = ((0.3490658503988659, 0.5235987755982988), (0.2, 0.3))


def _ours_closed_loop(start: tuple[float, float], delta: float, runs: int) -> dict[str, Any]:
    from pipeline.tasks.closed_loop import run_closed_loop  # the MPC's solvers: only here

    cfg = config.parse(compose_raw("scenario=ampyc_segway_smpc", f"delta={delta}",
                                   f"scenario.start=[{start[0]!r},{start[1]!r}]",
                                   f"sim.n_trajectories={runs}"))
    row = run_closed_loop(cfg, {}).summary.row()
    return {key: row[key] for key in ("safety_rate", "path_safety_rate", "feasible",
                                      "feasible_rate", "no_plan_count", "total_cost")}


def _ampyc_closed_loop(python: str, start: tuple[float, float], runs: int
                       ) -> dict[str, Any]:
    script = REPO / "tests" / "peers" / "ampyc_smpc_closed_loop.py"
    x0 = [str(float(np.degrees(v))) for v in start]
    out = subprocess.run([python, str(script), "--x0", *x0, "--runs", str(runs),
                          *map(str, DELTAS)], check=True, capture_output=True, text=True,
                         cwd=REPO)
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def closed_loop_table(python: str | None, runs: int) -> list[str]:
    """The closed-loop comparison's markdown lines (ampyc's columns only with ``python``)."""
    header = ["x0", "δ"]
    if python is not None:
        header += ["ampyc RI-SMPC: left a constraint (state / input), mean cost",
                   "ampyc IF-SMPC: left a constraint (state / input), mean cost"]
    header += ["ours (`shaped`): left a constraint, feasible at t = 0, steps without a plan, "
               "mean cost"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for start in STARTS:
        peer = None if python is None else _ampyc_closed_loop(python, start, runs)
        for delta in DELTAS:
            label = f"({np.degrees(start[0]):.1f}°, {np.degrees(start[1]):.1f}°)"
            row = [label, f"{delta:g}"]
            if peer is not None:
                for kind in ("RI", "IF"):
                    r = peer[kind][str(delta)]
                    row.append(f"{r['violation_rate']:.3f} ({r['state_violation_rate']:.3f} / "
                               f"{r['input_violation_rate']:.3f}), {r['mean_cost']:.1f}"
                               + (f"; {r['unsolved_steps']} unsolved steps"
                                  if r["unsolved_steps"] else ""))
            ours = _ours_closed_loop(start, delta, runs)
            row.append(f"{1.0 - ours['safety_rate']:.3f}, "
                       f"{'yes' if ours['feasible'] else 'no'} "
                       f"({ours['feasible_rate']:.2f} of the runs), {ours['no_plan_count']}, "
                       f"{ours['total_cost']:.2f}")
            lines.append("| " + " | ".join(row) + " |")
    return lines


def _ampyc(python: str | None) -> dict[str, Any] | None:
    if python is None:
        return None
    script = REPO / "tests" / "peers" / "ampyc_segway.py"
    out = subprocess.run([python, str(script), *map(str, DELTAS)], check=True,
                         capture_output=True, text=True, cwd=REPO)
    # ampyc prints its own progress lines first: the JSON is the last line
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> None:
    """Write the side-by-side table to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--ampyc", help="a Python with ampyc 0.0.3 installed")
    parser.add_argument("--samples", type=int, default=400_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", type=int, default=200,
                        help="closed-loop trajectories per controller, start and δ")
    args = parser.parse_args(argv)
    cfg = config.parse(compose_raw("system=ampyc_segway"))
    model = assemble.build_model(cfg)
    system = model.system
    A = system.jac_x(np.zeros(system.n), np.zeros(system.p))
    covariance = assemble.gaussian_covariance(model.noise)
    assert covariance is not None
    exact = exact_quantiles(A, covariance, cfg.T, DELTAS, args.samples, args.seed)
    peer = _ampyc(args.ampyc)
    degrees = np.degrees
    header = ["δ", "exact, each row alone (all t)", "exact, both rows, Σ_t's shape (all t)",
              "exact, both rows, one box (all t)"]
    if peer is not None:
        header += ["ampyc p = 1 - δ (per t)", "ampyc p = 1 - δ/T (all t)"]
    ours = ("kohler", "prs", "prs_union", "prs_union bound.rows=true", "shaped", "liu_metric")
    header += ["kohler (per t)", "prs (per t)", "prs_union (all t)",
               "prs_union, rows: true (all t, the box's rows)", "shaped (all t)",
               "liu_metric (all t)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for delta in DELTAS:
        truth, box = exact.per_time_shape[delta], exact.box[delta]

        def cell(values: np.ndarray, truth: np.ndarray = truth, box: np.ndarray = box) -> str:
            ratio, to_box = values / truth, values / box
            return (f"{degrees(values[0]):.2f} / {degrees(values[1]):.2f} "
                    f"({ratio[0]:.2f}× / {ratio[1]:.2f}×; box {to_box[0]:.2f}× / "
                    f"{to_box[1]:.2f}×)")

        def pair(values: np.ndarray) -> str:
            return f"{degrees(values[0]):.2f} / {degrees(values[1]):.2f}"

        row = [f"{delta:g}", pair(exact.per_row[delta]), pair(truth), pair(box)]
        if peer is not None:
            # ampyc's rows: +x1, -x1, +x2, -x2
            row += [cell(np.asarray(peer[key][str(delta)])[[0, 2]])
                    for key in ("per_time", "union")]
        row += [cell(tightening(_ours(b, delta))) for b in ours]
        lines.append("| " + " | ".join(row) + " |")
    K = None if peer is None else ", ".join(f"{k:.4g}" for k in peer["K"])
    notes = [
        "",
        f"*Largest tightening over t = 0..{cfg.T} of |x1| <= 30° / |x2| <= 45°, degrees "
        "(in brackets: the ratio to the exact quantile in Σ_t's shape, then to the exact one "
        "box). Exact: "
        f"{args.samples} simulated error trajectories, seed {args.seed}. ampyc 0.0.3's "
        f"compute_prs"
        + (f" (its tube gain K = [{K}])" if K else " was not run (no --ampyc)")
        + "; ours through `system=ampyc_segway` (A + BK with K = [-13.058, -9.451]). The exact "
        "quantile in Σ_t's shape (Σ_t the error's exact covariance at t) is the smallest s with "
        "|e_t,i| <= s sqrt(Σ_t,ii) for both rows and all t, shown as its largest tightening "
        "s max_t sqrt(Σ_t,ii): the shape ampyc tightens each row with, so its union bound's "
        "ratio to it is that bound's own slack. One box (the smallest common multiple of the "
        "stationary standard deviations bounding both rows at all t) is tighter still, because "
        "it may spend more of δ at early t. `prs_union` with `rows: true` tightens each of "
        "the box's 4 rows by Φ⁻¹(1 - δ/(4T)) sqrt(Σ_t,ii), a union over rows and t (one "
        "scalar quantile per row where the ellipsoid takes a χ²₂ one): it covers those rows "
        "only, so a run with obstacles refuses it.*",
    ]
    closed = closed_loop_table(args.ampyc, args.runs)
    closed_notes = [
        "",
        f"*Closed loops, {args.runs} noisy trajectories of {cfg.T} steps per cell. A trajectory "
        "left a constraint if |x1| > 30° or |x2| > 45° at some step (ampyc: also |u| > 5 for "
        "its total input u = K(x - x̄) + v; ours: the input box |v| <= 5 is on the input beside "
        "the tube feedback, which our MPC never exceeds, and the feedback itself is not "
        "constrained). ampyc at p = 1 - δ per time, as its SMPCs use it; ours at δ for the "
        "whole trajectory. Costs are each controller's own: ampyc's Σ xᵀx + 10 u² of its total "
        "input, ours Σ xᵀx + 10 v² of the input beside the feedback; they are not comparable "
        "with each other. Where ours has no verified plan (from ampyc's x0 its eroded box is "
        "too small at first), the stabiliser alone is applied.*",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines + notes + ["", "**Closed loop.**", ""] + closed
                      + closed_notes) + "\n"
    args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
