"""The paper's claims, measured: ``results/paper/claims.md`` from a directory of runs.

``python -m pipeline.report.claims RUNS_DIR --out results/paper/claims.md`` reads every
``runs.parquet`` below ``RUNS_DIR`` and evaluates each claim of the paper under every
(noise reading, Lipschitz choice) found there (THEORY sections 6 and 9). Each cell reports the
measured value and the run size; a claim "holds" only when the measurement shows it at the
paper's size, "holds at N = …" when it holds at a smaller size, and "fails" when the
measurement contradicts it. Nothing is tuned to match: where a claim fails, it says so.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.report import sound_variants
from pipeline.report.runs import METRIC, METRIC_BOUND, feasible, load_runs
from pipeline.report.tables import delta_table
from pipeline.sinks.atomic import write_text

__all__ = ["CLAIMS", "Verdict", "evaluate", "load_runs", "main", "markdown"]

PAPER_N = 1000  # the paper's Monte Carlo size
NOT_RUN = "not run here (`make reproduce-full` runs every cell)"
#: "our tube" is liu with the paper's or the estimated L, or liu in a contraction metric
OURS = ("liu", METRIC_BOUND)
#: the scenarios' obstacle-free variants, where every tube can be run (coverage under MPC)
FREE_SUFFIX = "_free"


@dataclass(frozen=True)
class Verdict:
    """One cell of the table: what was measured and whether the claim holds."""

    measured: str
    holds: str  # "holds", "holds at N = …", "fails", "not measured"


def _select(rows: pd.DataFrame, **equal) -> pd.DataFrame:
    keep = np.ones(len(rows), dtype=bool)
    for column, value in equal.items():
        if isinstance(value, tuple):
            keep &= rows[column].isin(value).to_numpy()
        elif isinstance(value, float):
            keep &= np.isclose(rows[column].astype(float), value, rtol=1e-9, atol=0.0)
        else:
            keep &= (rows[column] == value).to_numpy()
    return rows[keep]


def _monte_carlo_safe(system: str) -> Callable[[pd.DataFrame], Verdict]:
    def judge(rows: pd.DataFrame) -> Verdict:
        candidates = _select(rows, system=system, controller="mpc", bound=OURS, delta=1e-3)
        candidates = candidates[~candidates["scenario"].str.endswith(FREE_SUFFIX)]
        runs = candidates[candidates["noisy"] & (candidates["requested_trajectories"] > 1)]
        nominal = candidates[~candidates["noisy"] & (candidates["n_trajectories"] > 0)]
        if runs.empty and not nominal.empty and float(nominal["safety_rate"].min()) < 1.0:
            # no Monte Carlo, but the noise-free closed loop already hits an obstacle
            run = nominal.sort_values("safety_rate").iloc[0]
            return Verdict(f"no Monte Carlo run here; the noise-free closed loop itself is "
                           f"unsafe (no plan at {int(run.get('no_plan_count', 0))} steps; "
                           f"max reach {float(run['max_reach']):.3g})", "fails")
        if runs.empty:
            return Verdict(NOT_RUN, "not measured")
        run = runs.sort_values("requested_trajectories").iloc[-1]
        n = int(run["n_trajectories"])
        if run["setup_error"]:
            return Verdict(f"MPC cannot be set up: {run['setup_error']}", "fails")
        safe = round(float(run["safety_rate"]) * n)
        text = (f"{safe}/{n} safe (95% CI {run['safety_ci_low']:.4f}–"
                f"{run['safety_ci_high']:.4f}); feasible {float(run['feasible_rate']):.3f}; "
                f"max reach {float(run['max_reach']):.3g}")
        if safe < n:
            return Verdict(text, "fails")
        return Verdict(text, "holds" if n >= PAPER_N else f"holds at N = {n}")
    return judge


def _liu_feasible(rows: pd.DataFrame) -> Verdict:
    runs = _select(rows, system="unicycle", controller="mpc", bound=OURS, delta=1e-5,
                   d_min=1.04)
    runs = runs[~runs["noisy"]]
    if runs.empty:
        return Verdict(NOT_RUN, "not measured")
    run = runs.iloc[0]
    ok = bool(feasible(runs).iloc[0])
    why = f" ({run['setup_error']})" if run["setup_error"] else ""
    verdict = "feasible: a verified plan" if ok else "infeasible: no verified plan"
    text = (f"{verdict} at t = 0{why}; {int(run.get('fallback_count', 0))} fallbacks; "
            f"2 max reach = {2 * float(run['max_reach']):.3g} vs d_min = 1.04")
    return Verdict(text, "holds" if ok else "fails")


def _kohler_infeasible(rows: pd.DataFrame) -> Verdict:
    if (rows["lipschitz_choice"] == METRIC).all():
        return Verdict("no metric variant of the per-time bound", "not measured")
    runs = _select(rows, system="unicycle", controller="mpc", bound="kohler", d_min=1.04)
    runs = runs[~runs["noisy"] & (runs["delta"] <= 0.02 + 1e-12)]
    if runs.empty:
        return Verdict(NOT_RUN, "not measured")
    runs = runs.sort_values("delta", ascending=False)
    parts = [f"δ = {d:g}: {'feasible' if f else 'infeasible'}"
             for d, f in zip(runs["delta"], feasible(runs), strict=True)]
    holds = not feasible(runs).any()
    return Verdict("; ".join(parts), "holds" if holds else "fails")


def _stabiliser_unsafe(system: str) -> Callable[[pd.DataFrame], Verdict]:
    def judge(rows: pd.DataFrame) -> Verdict:
        if (rows["lipschitz_choice"] == METRIC).all():
            return Verdict("the stabiliser alone erodes nothing: see the other rows",
                           "not measured")
        runs = _select(rows, system=system, controller="stabiliser")
        runs = runs[runs["n_trajectories"] > 1]
        if runs.empty:
            return Verdict(NOT_RUN, "not measured")
        run = runs.sort_values("n_trajectories").iloc[-1]
        n = int(run["n_trajectories"])
        rate, high = float(run["safety_rate"]), float(run["safety_ci_high"])
        text = (f"safety {rate:.3f} ({round(rate * n)}/{n}; 95% CI up to {high:.3f}) "
                f"vs 1 - δ = {float(run['target_safety']):.3f}")
        # unsafe means: the interval excludes the guaranteed level
        return Verdict(text, "holds" if high < float(run["target_safety"]) else "fails")
    return judge


#: (claim as the paper states it, how it is measured)
CLAIMS: list[tuple[str, Callable[[pd.DataFrame], Verdict]]] = [
    ("Unicycle: all 1000 sampled MPC trajectories are safe at δ = 1e-3",
     _monte_carlo_safe("unicycle")),
    ("Unicycle, d_min = 1.04: our tube is feasible at δ = 1e-5", _liu_feasible),
    ("Unicycle, d_min = 1.04: the per-time (Köhler) bound is infeasible for δ <= 0.02",
     _kohler_infeasible),
    ("Quadrotor: all 1000 sampled MPC trajectories are safe at δ = 1e-3",
     _monte_carlo_safe("quadrotor")),
    ("Unicycle: the stabiliser alone is unsafe", _stabiliser_unsafe("unicycle")),
    ("Quadrotor: the stabiliser alone is unsafe", _stabiliser_unsafe("quadrotor")),
]


def _with_defaults(rows: pd.DataFrame) -> pd.DataFrame:
    """Columns older tables lack: the scenario name and the plane's erosion depth."""
    rows = rows.copy()
    if "scenario" not in rows:
        rows["scenario"] = ""
    if "max_reach" not in rows:
        rows["max_reach"] = rows["max_radius"]
    rows["max_reach"] = rows["max_reach"].fillna(rows["max_radius"])
    return rows


def evaluate(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (claim, reading, Lipschitz choice) with the verdict."""
    rows = _with_defaults(rows)
    out = []
    for (reading, choice), group in rows.groupby(["reading", "lipschitz_choice"], sort=True):
        for claim, judge in CLAIMS:
            verdict = judge(group)
            out.append({"claim": claim, "reading": reading, "lipschitz": choice,
                        "measured": verdict.measured, "holds": verdict.holds})
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame, rows: pd.DataFrame, command: str = "make reproduce") -> str:
    """The claims table, one section per claim, one line per (reading, Lipschitz choice);
    ``command`` is what regenerates it."""
    L = (rows.groupby(["system", "lipschitz_choice"])["L"].first().unstack(0)
         if "L" in rows else None)
    lines = ["# The paper's claims, measured", "",
             f"Regenerated by `{command}` (`python -m pipeline.report.claims`). Noise readings "
             "(THEORY section 9): `literal` = variance 0.02η (unicycle) / 0.05η (quadrotor); "
             "`eta_squared` = 0.02η² / 0.05η². Lipschitz choices (THEORY section 6): `paper` = "
             "the paper's constants (not Euclidean Lipschitz constants of the systems), "
             "`estimated` = sampled max ‖∂f/∂x‖₂ over the configured region, `metric` = "
             "`bound=liu_metric`, the tube in the norm of a fitted contraction metric (its own "
             "L_M). Erosion depths are the tube's reach in the plane (max r_t for a ball).", ""]
    if L is not None:
        lines += ["L used: " + "; ".join(f"{choice}: " + ", ".join(
            f"{system} {value:.4g}" for system, value in L.loc[choice].items()
            if pd.notna(value)) for choice in L.index), ""]
    for claim, _ in CLAIMS:
        lines += [f"## {claim}", "", "| noise reading | L | measured | claim |",
                  "|---|---|---|---|"]
        for _, r in table[table["claim"] == claim].iterrows():
            lines.append(f"| {r['reading']} | {r['lipschitz']} | {r['measured']} | "
                         f"**{r['holds']}** |")
        lines.append("")
    lines += soundness(_with_defaults(rows))
    lines += sound_variants.section(_with_defaults(rows))
    # a sweep's jobs (DIR/0, DIR/1, ...) are listed once, as DIR/* with their count
    dirs = pd.Series(sorted(rows["run_dir"].unique()))
    job = dirs.str.rsplit("/", n=1).str[-1].str.isdigit()
    sweeps = dirs[job].str.rsplit("/", n=1).str[0].value_counts().sort_index()
    listed = [f"`{d}`" for d in dirs[~job]] + [f"`{d}/*` ({n} jobs)" for d, n in sweeps.items()]
    lines += ["Runs read: " + ", ".join(listed), ""]
    return "\n".join(lines)


#: what each Lipschitz choice is, as a statement (THEORY section 6, pipeline/metric.py)
CHOICES = {
    "paper": "the paper's constant: not a Lipschitz constant of f (‖∂f/∂x‖₂ >= 1), unsound",
    "estimated": "sampled max ‖∂f/∂x‖₂: a lower bound on the supremum; the L >= 1 branch",
    METRIC: "sampled max ‖M^½ ∂f/∂x M^-½‖₂ of a fitted metric M: a lower bound on the "
            "supremum in ‖·‖_M",
}


def soundness(rows: pd.DataFrame, delta: float = 1e-3) -> list[str]:
    """The section comparing the three Lipschitz choices, eta_squared noise.

    Per system and choice: L, the erosion depth ``2 max reach`` at δ, the MPC in the paper's
    scenario at δ (noise-free run, else the Monte Carlo), the tube's coverage under MPC
    feedback in the obstacle-free scenario and the visited-region Lipschitz check; then the
    smallest feasible gap width of the unicycle's feasibility sweeps per δ.
    """
    rows = rows[(rows["reading"] == "eta_squared") & (rows["controller"] == "mpc")
                & rows["bound"].isin(OURS)]
    if rows.empty:
        return []
    lines = ["## Sound tubes: the paper's L, the estimated Euclidean L, a contraction metric",
             "", f"eta_squared noise, δ = {delta:g}. Coverage: the trajectories whose error "
             "stayed in the tube at every t (in the tube's norm; in position: the position "
             "error in the tube's shadow), under MPC feedback in the obstacle-free variant of "
             "each scenario (every tube fits there; the closed loops are the same for every "
             "choice, only the tube differs). "
             "Visited check: the share of visited steps whose one-step ratio "
             "‖f(X,u) - f(x,u)‖/‖X - x‖ (in the tube's norm) exceeded the L used.", "",
             "| system | Lipschitz | what L is | L | 2 max reach | paper scenario | coverage "
             "(no obstacles) | visited steps above L |", "|---|---|---|---|---|---|---|---|"]
    for system in ("unicycle", "quadrotor"):
        for choice in ("paper", "estimated", METRIC):
            group = _select(rows, system=system, lipschitz_choice=choice, delta=delta)
            if group.empty:
                continue
            free = group[group["scenario"].str.endswith(FREE_SUFFIX) & group["noisy"]]
            paper = group[~group["scenario"].str.endswith(FREE_SUFFIX)]
            if system == "unicycle":
                paper = paper[np.isclose(paper["d_min"].astype(float), 1.04)]
            anchor = (free if not free.empty else group).iloc[0]
            lines.append(f"| {system} | {choice} | {CHOICES[choice]} | {float(anchor['L']):.5g} "
                         f"| {2 * float(anchor['max_reach']):.3g} | {_scenario_cell(paper)} | "
                         f"{_coverage_cell(free)} | {_visited_cell(free)} |")
    lines.append("")
    sweep = rows[(rows["system"] == "unicycle") & ~rows["noisy"]
                 & ~rows["scenario"].str.endswith(FREE_SUFFIX) & rows["d_min"].notna()]
    if not sweep.empty and sweep["d_min"].nunique() > 1:
        grid = sorted(sweep["d_min"].astype(float).unique())
        deltas = sorted(sweep["delta"].unique(), reverse=True)
        lines += [f"Unicycle: smallest feasible gap width d_min on the grid "
                  f"{', '.join(f'{d:g}' for d in grid)} (noise-free MPC, feasible: a "
                  "verified plan at t = 0; — none on the grid)", ""]

        def smallest(at: pd.DataFrame) -> str:
            ok = at[feasible(at).to_numpy()]["d_min"]
            # the grid's smallest gap fitting says only "this narrow or narrower"
            below = "" if not len(ok) else ("≤ " if ok.min() <= grid[0] else "")
            return "not run" if at.empty else f"{below}{ok.min():g}" if len(ok) else "—"

        choices = [(c, sweep[sweep["lipschitz_choice"] == c]) for c in ("paper", "estimated",
                                                                         METRIC)]
        lines += delta_table("Lipschitz", deltas, [(c, g) for c, g in choices if not g.empty],
                             smallest)
        lines.append("")
    return lines


def _scenario_cell(runs: pd.DataFrame) -> str:
    if runs.empty:
        return "not run here"
    free = runs[~runs["noisy"]]
    run = (free if not free.empty else runs).iloc[0]
    if run["setup_error"]:
        return "cannot be set up (X_f is not in the eroded safe set)"
    steps = "noise-free run" if not run["noisy"] else f"{int(run['n_trajectories'])} noisy runs"
    ok = bool(feasible(pd.DataFrame([run])).iloc[0])
    return (f"feasible: {ok} ({steps}; {int(run.get('fallback_count', 0))} fallbacks, "
            f"{int(run.get('no_plan_count', 0))} steps without a plan)")


def _coverage_cell(runs: pd.DataFrame) -> str:
    if runs.empty:
        return "not run here"
    run = runs.sort_values("n_trajectories").iloc[-1]
    n = int(run["n_trajectories"])
    text = (f"{round(float(run['coverage_rate']) * n)}/{n} (95% CI "
            f"{float(run['coverage_ci_low']):.3f}–{float(run['coverage_ci_high']):.3f})")
    if "coverage_position_rate" in run and pd.notna(run["coverage_position_rate"]):
        text += f"; in position {round(float(run['coverage_position_rate']) * n)}/{n}"
    return text


def _visited_cell(runs: pd.DataFrame) -> str:
    if runs.empty or "lipschitz_exceeded_fraction" not in runs:
        return "not run here"
    run = runs.sort_values("n_trajectories").iloc[-1]
    return (f"{100 * float(run['lipschitz_exceeded_fraction']):.1f}% of "
            f"{int(run['lipschitz_checked_steps'])} (max ratio "
            f"{float(run['lipschitz_max_visited_ratio']):.3g})")


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.report.claims RUNS_DIR ... --out FILE``: write the claims table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="directories searched for runs")
    parser.add_argument("--out", type=Path, default=Path("results/paper/claims.md"))
    parser.add_argument("--command", default="make reproduce",
                        help="the command the table names as regenerating it")
    args = parser.parse_args(argv)
    rows = pd.concat([load_runs(root) for root in args.runs], ignore_index=True)
    text = markdown(evaluate(rows), rows, args.command)
    write_text(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
