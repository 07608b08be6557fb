"""The paper's closed-loop figures from two run directories (matplotlib PNG).

``python -m pipeline.report.figures --mpc DIR --stabiliser DIR --out DIR --name NAME`` reads a Monte
Carlo run of the MPC and one of the stabiliser alone (``sim.controller=stabiliser``), both
written by ``python -m pipeline.run``, and draws

- ``NAME_trajectories.png``: the MPC's sampled trajectories among the obstacles (Fig. 1(a),
  Fig. 2 left);
- ``NAME_costs.png``: the instantaneous cost of every sample, their mean and the noise-free
  closed loop (Fig. 1(b));
- ``NAME_stabiliser.png``: the MPC's nominal against the stabiliser-only nominal, the eroded
  safe set and samples of the stabiliser-only system (Fig. 1(c), Fig. 2 right).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.geometry import from_config
from pipeline.report.plots import save_figure
from pipeline.sinks.parquet import read_table
from pipeline.systems import SYSTEMS

__all__ = ["plot_costs", "plot_stabiliser_comparison", "plot_trajectories"]


def _load(run_dir: str | Path) -> tuple[pd.Series, pd.DataFrame, pd.DataFrame]:
    run_dir = Path(run_dir)
    return (read_table(run_dir / "runs.parquet").iloc[0], read_table(run_dir / "steps.parquet"),
            read_table(run_dir / "trajectories.parquet"))


def _draw_obstacles(ax, run: pd.Series, inflation: float | None = None) -> None:
    for spec in json.loads(run["obstacles"]):
        obstacle = from_config(spec)
        if inflation:
            ax.fill(*obstacle.boundary(inflation).T, color="pink", alpha=0.6, lw=0)
        ax.fill(*obstacle.boundary().T, color="tab:red", alpha=0.85, lw=0)
    goal = json.loads(run.get("cfg.scenario.goal", "null") or "null")
    if goal is not None:
        ax.plot(goal[0], goal[1], marker="*", color="darkgreen", ms=11, ls="none",
                label="goal")
    radius = json.loads(run.get("cfg.scenario.terminal.radius", "null") or "null")
    if radius and goal is not None:
        angles = np.linspace(0, 2 * np.pi, 97)
        ax.plot(goal[0] + radius * np.cos(angles), goal[1] + radius * np.sin(angles),
                color="darkgreen", lw=1.2, ls="--", label="terminal set")


def _axes_labels(ax, run: pd.Series) -> None:
    # the plane's coordinates are the first two states of the run's system (a system whose
    # state names depend on its parameters, such as linear, is drawn as (p_x, p_y))
    system = SYSTEMS.get(run["system"])
    names = getattr(system, "plane_names", None) or getattr(system, "state_names",
                                                            ("p_x", "p_y"))[:2]
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def plot_trajectories(mpc_dir: str | Path, path: str | Path) -> Path:
    """The MPC's sampled actual trajectories among the true obstacles."""
    run, steps, trajectories = _load(mpc_dir)
    fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
    _draw_obstacles(ax, run)
    for positions in trajectories["positions"]:
        xy = np.stack(positions)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:orange", lw=0.5, alpha=0.35)
    nominal = np.stack(steps["x"])
    ax.plot(nominal[:, 0], nominal[:, 1], color="tab:blue", lw=1.5, label="nominal x (sample 0)")
    safe = run["safety_rate"] * run["n_trajectories"]
    ax.set_title(f"{int(run['n_trajectories'])} trajectories of the MPC ({run['bound']}, "
                 f"δ = {run['delta']:g}): {round(safe)} safe\n95% CI of the safety rate "
                 f"{run['safety_ci_low']:.4f}-{run['safety_ci_high']:.4f}; noise {run['noise']}",
                 fontsize=9)
    _axes_labels(ax, run)
    ax.legend(fontsize=8, loc="best")
    return save_figure(fig, path)


def plot_costs(mpc_dir: str | Path, path: str | Path) -> Path:
    """Instantaneous cost of every sample, their mean and the noise-free closed loop."""
    run, _, trajectories = _load(mpc_dir)
    costs = np.stack([np.asarray(c) for c in trajectories["stage_cost"]])
    t = np.arange(costs.shape[1])
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for row in costs:
        ax.plot(t, row, color="tab:red", lw=0.4, alpha=0.25)
    ax.plot(t, costs.mean(axis=0), color="tab:blue", lw=2, label="mean over samples")
    deterministic = run.get("deterministic_stage_cost")
    if deterministic is not None and len(deterministic):
        ax.plot(t, np.asarray(deterministic), color="black", lw=1.5, ls="--",
                label="noise-free closed loop")
    ax.plot([], [], color="tab:red", lw=1, label=f"{len(costs)} samples")
    ax.set_xlabel("time step t")
    ax.set_ylabel(r"instantaneous cost $L(X_t, u_t)$ ($\Phi(X_T)$ at T)")
    ax.set_title(f"cost: mean {run['total_cost']:.4g}, noise-free "
                 f"{run['deterministic_cost']:.4g}; gap J(X,u) - J̃(x,u) = {run['cost_gap']:.3g} "
                 f"(Thm 2 bound {run['thm2_bound']:.3g})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_stabiliser_comparison(mpc_dir: str | Path, stabiliser_dir: str | Path,
                               path: str | Path) -> Path:
    """MPC nominal vs stabiliser-only nominal, the eroded safe set, stabiliser samples."""
    run, steps, _ = _load(mpc_dir)
    stab_run, stab_steps, stab_trajectories = _load(stabiliser_dir)
    fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
    # the deepest erosion as a disc (an ellipsoidal tube's reach: its shadow lies inside)
    reach = run.get("max_reach")
    inflation = float(reach if reach is not None and np.isfinite(reach) else steps["r_t"].max())
    _draw_obstacles(ax, run, inflation=inflation)
    for positions in stab_trajectories["positions"]:
        xy = np.stack(positions)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:green", lw=0.4, alpha=0.25)
    ax.plot([], [], color="tab:green", lw=1,
            label=f"stabiliser alone, {int(stab_run['n_trajectories'])} samples: "
                  f"{stab_run['safety_rate']:.1%} safe")
    nominal = np.stack(steps["x"])
    stab_nominal = np.stack(stab_steps["x"])
    ax.plot(nominal[:, 0], nominal[:, 1], color="tab:blue", lw=2, label="MPC nominal x")
    ax.plot(stab_nominal[:, 0], stab_nominal[:, 1], color="tab:purple", lw=2,
            label="stabiliser-only nominal")
    ax.fill([], [], color="pink", label=f"eroded: obstacles ⊕ B(max reach = {inflation:.3g})")
    ax.set_title(f"{run['system']}: MPC vs the stabiliser alone ({run['bound']}, "
                 f"δ = {run['delta']:g})", fontsize=9)
    _axes_labels(ax, run)
    ax.legend(fontsize=7, loc="best")
    return save_figure(fig, path)




def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.report.figures --mpc DIR --stabiliser DIR ...``: draw the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mpc", type=Path, required=True, help="run dir of the MPC")
    parser.add_argument("--stabiliser", type=Path, required=True,
                        help="run dir of sim.controller=stabiliser")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--name", default="unicycle")
    args = parser.parse_args(argv)
    for path in (plot_trajectories(args.mpc, args.out / f"{args.name}_trajectories.png"),
                 plot_costs(args.mpc, args.out / f"{args.name}_costs.png"),
                 plot_stabiliser_comparison(args.mpc, args.stabiliser,
                                            args.out / f"{args.name}_stabiliser.png")):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
