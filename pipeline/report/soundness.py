"""The three Lipschitz choices side by side: how deep each erodes, and where the MPC still fits.

``python -m pipeline.report.soundness SWEEP_DIR ... --out DIR`` draws ``DIR/soundness.png`` and
writes ``DIR/soundness.parquet``:

- the erosion depth ``2 max_t reach_t`` against δ for each paper system under the paper's L
  (the L < 1 branch, unsound: THEORY section 6), the estimated Euclidean L (the L >= 1
  branch) and the contraction-metric tube (``bound=liu_metric``), computed from the bounds
  (no MPC), with the unicycle's gap width d_min = 1.04 for reference;
- the unicycle's smallest feasible d_min against δ, read from the feasibility sweeps'
  ``runs.parquet`` (noise-free MPC runs; a choice that fits no gap on the grid is drawn at the
  top edge, marked "none").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.assemble import at_delta, build_model
from pipeline.compose import load
from pipeline.report.claims import METRIC, load_runs
from pipeline.report.runs import feasible
from pipeline.sinks.parquet import SOUNDNESS_SCHEMA, write_table

__all__ = ["CHOICES", "depth_curves", "main", "plot", "smallest_feasible"]

#: label -> config overrides of each Lipschitz choice
CHOICES = {
    "paper": ("bound=liu", "lipschitz=paper"),
    "estimated": ("bound=liu", "lipschitz=estimated"),
    METRIC: ("bound=liu_metric",),
}
STYLE = {"paper": ("tab:red", "--"), "estimated": ("tab:gray", "-."), METRIC: ("tab:blue", "-")}


def depth_curves(deltas: np.ndarray, systems: tuple[str, ...] = ("unicycle", "quadrotor"),
                 reading: str = "eta_squared") -> pd.DataFrame:
    """``2 max reach`` of each system's tube under each Lipschitz choice at each δ."""
    rows = []
    for system in systems:
        for choice, overrides in CHOICES.items():
            cfg = load(f"system={system}", f"noise.reading={reading}", *overrides)
            for delta in deltas:
                model = build_model(at_delta(cfg, delta))  # a metric's fits come from the cache
                reach = model.erosion.max_reach
                rows.append({"system": system, "choice": choice, "delta": float(delta),
                             "L": model.L, "depth": 2.0 * reach})
    return pd.DataFrame(rows)


def smallest_feasible(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (Lipschitz choice, δ): the smallest d_min whose noise-free MPC run was feasible."""
    runs = runs[(runs["system"] == "unicycle") & ~runs["noisy"] & runs["d_min"].notna()
                & runs["bound"].isin(("liu", "liu_metric"))]
    out = []
    for (choice, delta), group in runs.groupby(["lipschitz_choice", "delta"]):
        ok = group[feasible(group).to_numpy()]["d_min"]
        out.append({"choice": choice, "delta": float(delta),
                    "smallest_d_min": float(ok.min()) if len(ok) else np.nan,
                    "largest_tried": float(group["d_min"].max())})
    return pd.DataFrame(out)


def plot(depths: pd.DataFrame, feasible: pd.DataFrame, out: Path,
         reference: float = 1.04) -> Path:
    """The three panels: depth vs δ per system, and the unicycle's smallest feasible d_min."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    for ax, system in zip(axes[:2], ("unicycle", "quadrotor"), strict=True):
        for choice, group in depths[depths["system"] == system].groupby("choice"):
            colour, line = STYLE[choice]
            ax.loglog(group["delta"], group["depth"], color=colour, ls=line, marker="o", ms=3,
                      label=f"{choice} (L = {group['L'].iloc[0]:.5g})")
        if system == "unicycle":
            ax.axhline(reference, color="black", lw=0.8, ls=":",
                       label=f"the paper's gap d_min = {reference:g}")
        ax.set_title(f"{system}: erosion depth 2 max reach")
        ax.set_xlabel("δ")
        ax.set_ylabel("2 max_t reach_t")
        ax.invert_xaxis()
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    ax = axes[2]
    if not feasible.empty:
        top = float(feasible["largest_tried"].max())
        bottom = float(feasible["smallest_d_min"].min()) if feasible[
            "smallest_d_min"].notna().any() else None
        for k, (choice, group) in enumerate(feasible.groupby("choice")):
            colour, line = STYLE.get(choice, ("black", "-"))
            group = group.sort_values("delta")
            fits = group["smallest_d_min"].notna()
            if fits.any():
                ax.semilogx(group["delta"][fits], group["smallest_d_min"][fits], color=colour,
                            ls=line, marker="o", label=choice)
            if (~fits).any():  # above the grid, one row per choice so none hides another
                ax.semilogx(group["delta"][~fits], np.full((~fits).sum(), top + 0.1 * (k + 1)),
                            color=colour, ls="none", marker="x", ms=8,
                            label=f"{choice}: none up to d_min = {top:g}")
        ax.axhline(top, color="black", lw=0.6, ls=":", label="largest d_min tried")
        if bottom is not None:
            ax.axhline(bottom, color="black", lw=0.6, ls="--",
                       label=f"smallest d_min tried ({bottom:g})")
        ax.invert_xaxis()
    ax.set_title("unicycle: smallest feasible d_min (noise-free MPC)")
    ax.set_xlabel("δ")
    ax.set_ylabel("d_min")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="center right")
    fig.suptitle("The paper's L (unsound), the estimated Euclidean L, and a contraction metric "
                 "(eta_squared noise)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "soundness.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.report.soundness SWEEP_DIR ... --out DIR``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweeps", type=Path, nargs="*",
                        help="feasibility sweep directories (their runs.parquet)")
    parser.add_argument("--out", type=Path, default=Path("results/figures"))
    parser.add_argument("--deltas", type=float, nargs="+",
                        default=[1e-1, 2e-2, 1e-2, 1e-3, 1e-5, 1e-8])
    args = parser.parse_args(argv)
    depths = depth_curves(np.array(args.deltas))
    runs = (pd.concat([load_runs(d) for d in args.sweeps], ignore_index=True) if args.sweeps
            else pd.DataFrame(columns=["system", "noisy", "d_min", "bound"]))
    feasible = smallest_feasible(runs) if not runs.empty else pd.DataFrame()
    path = plot(depths, feasible, args.out)
    table = depths
    if not feasible.empty:
        table = depths.merge(feasible.assign(system="unicycle"), how="left",
                             on=["system", "choice", "delta"])
    write_table(table, args.out / "soundness.parquet", SOUNDNESS_SCHEMA, allow_missing=True)
    print(depths.pivot_table(index="delta", columns=["system", "choice"], values="depth")
          .sort_index(ascending=False).to_string(float_format=lambda v: f"{v:.3g}"))
    if not feasible.empty:
        print(feasible.to_string(index=False))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
