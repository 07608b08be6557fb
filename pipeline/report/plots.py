"""Figures from result tables (matplotlib, PNG), readable without our code."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: figures are files
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

__all__ = ["BOUND_STYLE", "plot_feasibility", "plot_tube_comparison", "save_figure"]

#: dashed where a metric bound's curve lies on top of another's (the liu row in its norm)
_OVERLAY = (0, (4, 3))
#: Colour, line style and legend label of each bound, shared by every figure.
BOUND_STYLE: dict[str, tuple[str, Any, str]] = {
    "liu": ("tab:blue", "-", "Liu et al. (ours, trajectory-level)"),
    "kohler": ("tab:red", "--", "Köhler-style (per time only)"),
    "kohler_union": ("tab:orange", "-.", "Köhler + union bound (trajectory-level)"),
    "empirical": ("black", ":", "empirical, stabiliser only (estimate)"),
    "liu_metric": ("tab:cyan", _OVERLAY, "Liu et al. in a contraction metric (trajectory-level)"),
    "liu_certified": ("tab:cyan", _OVERLAY, "Liu et al., certified metric (trajectory-level)"),
    "prs": ("tab:purple", "--", "reachable sets, per time (linear Gaussian only)"),
    "prs_union": ("tab:purple", "-", "reachable sets + union bound (linear Gaussian only)"),
    "shaped": ("tab:green", "-", "shaped (ours: whole covariance, trajectory-level)"),
    "shaped_certified": ("tab:green", _OVERLAY, "shaped, certified metric (trajectory-level)"),
}


def _style(bound: str) -> tuple[str, Any, str]:
    return BOUND_STYLE.get(bound, ("tab:gray", "-", bound))


def plot_tube_comparison(curves: pd.DataFrame, widths: pd.DataFrame, path: str | Path,
                         reference_width: float | None = None) -> Path:
    """Radius vs t at the run's δ (left) and path width ``2·max_t r_t`` vs δ (right).

    Parameters
    ----------
    curves : pandas.DataFrame
        Rows of :data:`~pipeline.sinks.parquet.TUBE_SCHEMA` (one run).
    widths : pandas.DataFrame
        Rows of :data:`~pipeline.sinks.parquet.WIDTH_SCHEMA` (one run).
    path : path-like
        PNG to write.
    reference_width : float, optional
        A path width to mark (e.g. the paper's d_min = 1.04).
    """
    first = curves.iloc[0]
    fig, (ax_t, ax_d) = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    for bound, rows in curves.groupby("bound", sort=False):
        colour, style, label = _style(bound)
        rows = rows[rows["t"] >= 1]  # r_0 = 0 for every bound: e_0 = 0; log axis from t = 1
        ax_t.semilogy(rows["t"], rows["radius"], color=colour, linestyle=style, label=label,
                      lw=2)
    ax_t.set_xlabel("time step t")
    ax_t.set_ylabel(r"tube radius $r_{\delta,t}$ (log; $r_0 = 0$)")
    ax_t.set_title(f"radius vs t at δ = {first['delta']:g}")
    ax_t.grid(alpha=0.3)
    ax_t.legend(fontsize=8, loc="upper left")

    for bound, rows in widths.groupby("bound", sort=False):
        colour, style, label = _style(bound)
        ax_d.loglog(rows["delta"], rows["width"], color=colour, linestyle=style, label=label,
                    lw=2, marker="o", ms=3)
    if reference_width is not None:
        ax_d.axhline(reference_width, color="tab:green", lw=1.5,
                     label=f"available width {reference_width:g}")
    ax_d.invert_xaxis()  # safer to the right, as the guarantee 1 - δ grows
    ax_d.set_xlabel("δ (failure probability; 1 - δ grows to the right)")
    ax_d.set_ylabel(r"required path width $2\,\max_t r_{\delta,t}$")
    ax_d.set_title("path width each bound needs")
    ax_d.grid(alpha=0.3, which="both")
    ax_d.legend(fontsize=8, loc="upper left")
    # the source of L can be a sentence: wrapped, so the title is never cut at the edges
    norm = f", radii in the {first['norm']} norm" if "norm" in first else ""
    title = (f"{first['system']}: n = {first['n']}, T = {first['T']}, {first['noise']} "
             f"({first['noise_source']}), L = {first['L']:.4g}{norm}\n"
             + textwrap.fill(f"L: {first['lipschitz_source']}", width=150))
    fig.suptitle(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_feasibility(rows: pd.DataFrame, path: str | Path) -> Path:
    """Smallest feasible gap width ``d_min`` vs δ for each bound (the paper's Fig. 1(d)).

    Parameters
    ----------
    rows : pandas.DataFrame
        Gathered runs of a feasibility sweep (``bound``, ``delta``, ``d_min``,
        ``feasible_every_step``, ``max_radius``).
    path : path-like
        PNG to write.

    Notes
    -----
    A bound with no feasible ``d_min`` among the swept ones at some δ is drawn as an open
    triangle above the largest swept width. The thin lines are the widths ``2·max_t r_t`` the
    bounds erode by, a lower bound on any feasible gap.
    """
    from pipeline.tasks.gather import required_width

    widths = required_width(rows)
    top = float(rows["d_min"].max())
    fig, ax = plt.subplots(figsize=(7, 4.6), constrained_layout=True)
    for index, (bound, group) in enumerate(widths.groupby("bound", sort=False)):
        colour, style, label = _style(bound)
        feasible = group[np.isfinite(group["min_feasible_d_min"])]
        if len(feasible):
            ax.semilogx(feasible["delta"], feasible["min_feasible_d_min"], color=colour,
                        linestyle=style, marker="o", lw=2,
                        label=f"{label}: smallest feasible d_min")
        none = group[~np.isfinite(group["min_feasible_d_min"])]
        if len(none):
            # one row of markers per bound, so that they do not hide each other
            ax.scatter(none["delta"], np.full(len(none), top * (1.04 + 0.05 * index)), marker="^",
                       facecolors="none", edgecolors=colour, s=60,
                       label=f"{bound}: infeasible for every d_min <= {top:g}")
        erosion = rows[rows["bound"] == bound].groupby("delta")["max_radius"].first()
        ax.semilogx(erosion.index, 2 * erosion.to_numpy(), color=colour, lw=0.8, alpha=0.6)
    ax.set_xscale("log")
    ax.invert_xaxis()
    ax.set_ylim(0, top * 1.25)
    ax.set_xlabel("δ (1 - δ grows to the right)")
    ax.set_ylabel("gap width d_min")
    swept = ", ".join(f"{d:g}" for d in sorted(rows["d_min"].unique()))
    ax.set_title(f"smallest gap d_min (swept: {swept}) the MPC gets through, noise-free\n"
                 "thin lines: 2·max_t r_t (the gap is crossed before r_t peaks, so less can do)",
                 fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower left")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def save_figure(fig, path: str | Path) -> Path:
    """Save ``fig`` to ``path`` (parents created) at the reports' resolution and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
