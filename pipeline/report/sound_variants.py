"""The paper's examples beside their sound variants: claims, coverage, per-step checks.

Four choices, eta_squared noise, δ = 1e-3 unless a claim says otherwise:

- the paper's unicycle (Aicardi stabiliser) with the paper's L = 0.96: not a Lipschitz
  constant of f; no bounded metric gives L < 1 near the goal (THEORY section 11);
- ``system=unicycle_lookahead``: the look-ahead point's error is exactly linear, L = 1 - ηk;
- the paper's quadrotor with the paper's L = 0.9985 (not a Lipschitz constant of f);
- ``scenario=quadrotor_certified``: a contraction metric certified on a box, the nominal kept
  in the box shrunk by the tube (``bound=liu_certified``).

``python -m pipeline.report.sound_variants RUNS_DIR ... --out DIR`` draws
``DIR/sound_variants.png`` (each choice's measured miss rate of its tube against δ, with its
Clopper-Pearson interval: a choice is violated where its interval lies above the line
miss = δ) and prints the markdown section :func:`section` (also part of the claims table).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.report.plots import save_figure
from pipeline.report.runs import config_value, feasible, load_runs
from pipeline.report.tables import at_delta, delta_table
from pipeline.sinks.parquet import read_table

__all__ = ["VARIANTS", "coverage_of", "figure", "main", "section"]

#: label -> (system, scenario, bound) of each choice's Monte Carlo run
VARIANTS = {
    "unicycle, paper L (Aicardi)": ("unicycle", "unicycle_gap", "liu"),
    "unicycle, look-ahead point (exact L)": ("unicycle_lookahead", "unicycle_lookahead_gap", "liu"),
    "quadrotor, paper L": ("quadrotor", "quadrotor_obstacle", "liu"),
    "quadrotor, certified box": ("quadrotor", "quadrotor_certified", "liu_certified"),
}
STYLE = {"unicycle, paper L (Aicardi)": ("tab:red", "o"),
         "unicycle, look-ahead point (exact L)": ("tab:blue", "s"),
         "quadrotor, paper L": ("tab:orange", "^"),
         "quadrotor, certified box": ("tab:green", "D")}
PAPER_N = 1000


def _runs(rows: pd.DataFrame, system: str, scenario: str, bound: str, *, noisy: bool,
          controller: str = "mpc") -> pd.DataFrame:
    keep = ((rows["system"] == system) & (rows["scenario"] == scenario)
            & (rows["bound"] == bound) & (rows["controller"] == controller)
            & (rows["noisy"] == noisy) & (rows["reading"] == "eta_squared")
            & (rows["lipschitz_choice"] == "paper"))
    return rows[keep]


def _monte_carlo(rows: pd.DataFrame, label: str) -> pd.Series | None:
    system, scenario, bound = VARIANTS[label]
    runs = _runs(rows, system, scenario, bound, noisy=True)
    runs = at_delta(runs, 1e-3)
    runs = runs[runs["n_trajectories"] > 1]
    return None if runs.empty else runs.sort_values("n_trajectories").iloc[-1]


def coverage_of(rows: pd.DataFrame) -> pd.DataFrame:
    """Every choice's coverage checks (from its Monte Carlo run's coverage.parquet)."""
    frames = []
    for label in VARIANTS:
        run = _monte_carlo(rows, label)
        path = None if run is None else Path(run["run_dir"]) / "coverage.parquet"
        if path is None or not path.exists():
            continue
        frame = read_table(path)
        frame.insert(0, "choice", label)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _feasibility(rows: pd.DataFrame, bound: str) -> dict[float, bool]:
    runs = _runs(rows, "unicycle_lookahead", "unicycle_lookahead_gap", bound, noisy=False)
    runs = runs[np.isclose(runs["d_min"].astype(float), 1.04)]
    return {float(d): bool(f) for d, f in zip(runs["delta"], feasible(runs), strict=True)}


def section(rows: pd.DataFrame) -> list[str]:
    """The claims table's section on the sound variants (empty if none was run)."""
    if "unicycle_lookahead" not in set(rows["system"]) and not (
            rows["bound"] == "liu_certified").any():
        return []
    lines = ["## The sound variants", "",
             "eta_squared noise. `unicycle_lookahead`: the look-ahead point's error is exactly "
             "linear (L = 1 - ηk = 0.96, no sampling; noise σ_q² = (1 + ℓ²)σ² plus a bias "
             "ℓσ²/2 per step; obstacles inflated by ℓ + r_q). `quadrotor_certified`: the "
             f"metric's L_M certified on the box {_box_text(rows)} (grid + margin), the "
             "nominal kept in the box shrunk by the tube. README: which guarantee holds where.",
             "", "| claim | measured | verdict |", "|---|---|---|"]
    ours, kohler = _feasibility(rows, "liu"), _feasibility(rows, "kohler")
    for delta in (1e-3, 1e-5):
        if delta in ours:
            lines.append(f"| look-ahead unicycle, d_min = 1.04: our tube feasible at δ = "
                         f"{delta:g} | {'a' if ours[delta] else 'no'} verified plan at t = 0 "
                         f"(noise-free) | **{'holds' if ours[delta] else 'fails'}** |")
    small = {d: f for d, f in kohler.items() if d <= 0.02 + 1e-12}
    if small:
        text = "; ".join(f"δ = {d:g}: {'feasible' if f else 'infeasible'}"
                         for d, f in sorted(small.items(), reverse=True))
        lines.append(f"| look-ahead unicycle, d_min = 1.04: the per-time bound infeasible for "
                     f"δ <= 0.02 | {text} | **{'fails' if any(small.values()) else 'holds'}** |")
    for label in VARIANTS:
        run = _monte_carlo(rows, label)
        if run is None:
            continue
        n = int(run["n_trajectories"])
        safe = round(float(run["safety_rate"]) * n)
        verdict = "fails" if safe < n else ("holds" if n >= PAPER_N else f"holds at N = {n}")
        lines.append(f"| {label}: Monte Carlo safe at δ = 1e-3 | {safe}/{n} safe (95% CI "
                     f"{float(run['safety_ci_low']):.4f}–{float(run['safety_ci_high']):.4f}); "
                     f"feasible {float(run['feasible_rate']):.3f}; fallbacks "
                     f"{int(run['fallback_count'])} | **{verdict}** |")
        lines.append(_step_check(label, run))
        if label == "quadrotor, certified box":
            lines.append(_task_check(label, run))
    stabiliser = _runs(rows, "unicycle_lookahead", "unicycle_lookahead_gap", "liu", noisy=True,
                       controller="stabiliser")
    if not stabiliser.empty:
        run = stabiliser.sort_values("n_trajectories").iloc[-1]
        n, rate = int(run["n_trajectories"]), float(run["safety_rate"])
        unsafe = float(run["safety_ci_high"]) < float(run["target_safety"])
        lines.append(f"| look-ahead unicycle: the stabiliser alone (ũ = 0) is unsafe | safety "
                     f"{rate:.3f} ({round(rate * n)}/{n}; 95% CI up to "
                     f"{float(run['safety_ci_high']):.3f}) | **{'holds' if unsafe else 'fails'}**"
                     " |")
    lines.append("")
    coverage = coverage_of(rows)
    if not coverage.empty:
        deltas = sorted(coverage["delta"].unique(), reverse=True)
        lines += ["Coverage of each choice's tube by its own Monte Carlo's error paths "
                  "(trajectories leaving the tube at some t; two-sided 95% Clopper-Pearson; "
                  "**violated** when the interval lies above δ; the tube holds for any shared "
                  "input, so one closed loop tests it at every δ):", ""]
        lines += delta_table("choice", deltas, coverage.groupby("choice", sort=False),
                             _coverage_cell)
        lines.append("")
    return lines


def _coverage_cell(at: pd.DataFrame) -> str:
    if at.empty:
        return "not run"
    r = at.iloc[0]
    return (f"{int(r['misses'])}/{int(r['n_trajectories'])} "
            f"({float(r['miss_ci_low']):.3g}–{float(r['miss_ci_high']):.3g}) **{r['verdict']}**")


#: How close to the goal a trajectory's final position must be for the task to count as done.
GOAL_TOLERANCE = 0.1


def goal_distances(run: pd.Series) -> np.ndarray:
    """Each trajectory's distance ‖p_T - goal‖ at T (from its trajectories.parquet)."""
    path = Path(run["run_dir"]) / "trajectories.parquet"
    if not path.exists():
        return np.zeros(0)
    goal = np.asarray(config_value(run["cfg.scenario.goal"]), dtype=float)[:2]
    finals = np.array([np.asarray(p[-1], dtype=float) for p in read_table(path)["positions"]])
    return np.linalg.norm(finals - goal, axis=1)


def _task_check(label: str, run: pd.Series) -> str:
    distances = goal_distances(run)
    if not distances.size:
        return f"| {label}: the task reaches the goal by T | not recorded | **not run** |"
    done = int(np.sum(distances <= GOAL_TOLERANCE))
    return (f"| {label}: the task reaches the goal by T (‖p_T‖ <= {GOAL_TOLERANCE:g}) | "
            f"{done}/{distances.size} trajectories; ‖p_T‖ median {np.median(distances):.3f}, "
            f"max {distances.max():.3f} | **{'holds' if done == distances.size else 'fails'}** |")


def _box_text(rows: pd.DataFrame) -> str:
    """The certified box of the certified quadrotor's runs, as the config gives it."""
    runs = rows[rows["bound"] == "liu_certified"]
    if runs.empty or "cfg.bound.box.low" not in runs:
        return "of its config"
    low = config_value(runs["cfg.bound.box.low"].iloc[0])
    high = config_value(runs["cfg.bound.box.high"].iloc[0])
    names = ("p_x", "p_z", "θ", "v_x", "v_z", "θ̇")
    return ", ".join(f"{name} ∈ [{lo:g}, {hi:g}]" for name, lo, hi in zip(names, low, high,
                                                                         strict=True)
                     if lo is not None and hi is not None)


def _step_check(label: str, run: pd.Series) -> str:
    residual = float(run.get("exactness_max_residual", np.nan))
    excess = float(run.get("region_max_excess", np.nan))
    if np.isfinite(residual):
        ok = residual <= 1e-9
        return (f"| {label}: the error model is exact at every visited step | largest "
                f"q-residual {residual:.2g} over {int(run['n_trajectories'])} × T steps | "
                f"**{'holds' if ok else 'fails'}** |")
    if np.isfinite(excess):
        ok = excess <= 0
        return (f"| {label}: the actual state stays in the certified box | worst excess "
                f"{excess:.3g} (negative: inside) | **{'holds' if ok else 'fails'}** |")
    share = float(run.get("lipschitz_exceeded_fraction", np.nan))
    return (f"| {label}: the tube's L holds at the visited steps | one-step ratio above L at "
            f"{100 * share:.1f}% of {int(run.get('lipschitz_checked_steps', 0))} visited "
            f"steps | **{'holds' if share == 0 else 'fails'}** |")


def figure(rows: pd.DataFrame, path: str | Path) -> Path:
    """Miss rate of each choice's tube against δ (log-log), with the line miss = δ."""
    coverage = coverage_of(rows)
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.2), sharey=True)
    for ax, system in zip(axes, ("unicycle", "quadrotor"), strict=True):
        floor = 1e-4
        for label, group in coverage.groupby("choice", sort=False):
            if not label.startswith(system):
                continue
            colour, marker = STYLE[label]
            group = group.sort_values("delta")
            rate = np.maximum(group["miss_rate"].to_numpy(), floor)
            low = np.maximum(group["miss_ci_low"].to_numpy(), floor)
            high = np.maximum(group["miss_ci_high"].to_numpy(), floor)
            n = int(group["n_trajectories"].iloc[0])
            ax.errorbar(group["delta"], rate, yerr=[rate - low, high - rate], color=colour,
                        marker=marker, capsize=3, label=f"{label.split(', ', 1)[1]} (N = {n})")
        grid = np.logspace(-5, 0, 50)
        ax.plot(grid, grid, color="black", lw=1, label="miss rate = δ (the tube's claim)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(5e-4, 1)
        ax.set_ylim(floor / 2, 1.2)
        ax.set_xlabel("δ the tube is computed for")
        ax.set_title(system)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16))
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel(f"measured miss rate (95% CI; 0 drawn at {1e-4:g})")
    fig.suptitle("Does the tube hold where the trajectories go? Above the line: violated")
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.report.sound_variants RUNS_DIR ... --out DIR``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="directories searched for runs")
    parser.add_argument("--out", type=Path, required=True, help="directory of the figure")
    args = parser.parse_args(argv)
    rows = pd.concat([load_runs(root) for root in args.runs], ignore_index=True)
    print(f"wrote {figure(rows, args.out / 'sound_variants.png')}")
    print("\n".join(section(rows)))


if __name__ == "__main__":
    main()
