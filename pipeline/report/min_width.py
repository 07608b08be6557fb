"""Fig. 1(d), measured: the narrowest gap each bound gets through against δ.

Drawn from the tables of ``experiment=min_width`` (:mod:`pipeline.tasks.min_width`): the
narrowest feasible width per bound (bisection), beside the analytic widths (``2 max_t
reach_t``, and ``2 reach`` at the step where the nominal crosses the gap, which explains why
less than the first can do), with a reference width (the paper's d_min = 1.04) and the δ at
which each bound stops fitting it, read off the measured curve.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.report.plots import save_figure
from pipeline.report.tables import delta_table

__all__ = ["layout_note", "markdown", "plot", "stops_fitting"]

COLOURS = {"liu": "tab:blue", "kohler": "tab:red", "kohler_union": "tab:purple"}


def stops_fitting(results: pd.DataFrame, width: float) -> dict[str, str]:
    """Per bound: between which measured δ its narrowest width passes ``width``."""
    out = {}
    for bound, group in results.groupby("bound", sort=False):
        group = group.sort_values("delta", ascending=False)
        fits = (group["narrowest"] <= width).fillna(False).to_numpy(dtype=bool)
        deltas = group["delta"].to_numpy()
        if fits.all():
            out[bound] = f"fits at every δ down to {deltas[-1]:g}"
        elif not fits.any():
            out[bound] = f"fits at no δ from {deltas[0]:g}"
        else:
            last = int(np.nonzero(fits)[0].max())
            out[bound] = (f"fits down to δ = {deltas[last]:g}, not at {deltas[last + 1]:g}"
                          if last + 1 < len(deltas) else f"fits down to {deltas[last]:g}")
    return out


def markdown(results: pd.DataFrame, reference: float | None = None) -> str:
    """The bisections as a markdown table (narrowest widths per bound and δ), and against
    ``reference`` (the scenario's d_min) the δ at which each bound stops fitting it."""
    deltas = sorted(results["delta"].unique(), reverse=True)

    def cell(at: pd.DataFrame) -> str:
        row = at.iloc[0]
        value = f"{row.narrowest:.3f}" if np.isfinite(row.narrowest) else "—"
        return f"{value} ({row.max_width:.3g}; {row.crossing_width:.3g})"

    lines = ["# Narrowest gap width per bound (bisection, `experiment=min_width`)", "",
             "Noise-free MPC in the gap scenario; feasible = a verified plan at t = 0 (Thm 1). "
             "Each cell: narrowest feasible width (2 max_t reach_t; 2 reach at the crossing "
             "step). —: none up to the bracket's cap.", ""]
    lines += delta_table("bound", deltas, results.groupby("bound", sort=False), cell)
    if reference is not None:
        fits = stops_fitting(results, reference)
        lines += ["", f"Against d_min = {reference:g}: "
                  + "; ".join(f"{b} {t}" for b, t in fits.items()) + "."]
    return "\n".join(lines) + "\n"


def layout_note(layout: Mapping[str, Any]) -> str:
    """What "width" means in the gap layout, in words."""
    return (f"the wall: {layout.get('per_side')} circles of radius {layout.get('radius')} on "
            f"each side of the gap (overlapping, 1.8 r apart), across start → goal at "
            f"{layout.get('position')} of the way, the gap's centre {layout.get('gap_offset')} "
            "to the side; the circles bordering the gap sit d_min/2 + r from its centre, so "
            "the wall moves outward as the gap widens")


def plot(results: pd.DataFrame, probes: pd.DataFrame, path: str | Path,
         reference: float | None = None, layout: Mapping[str, Any] | None = None) -> Path:
    """Measured narrowest width (solid), 2 max reach (dashed), 2 reach at the crossing
    (dotted) per bound against δ; bisections that found nothing up to their cap at the top."""
    fig, ax = plt.subplots(figsize=(8.5, 7.2))
    fig.subplots_adjust(left=0.09, right=0.98, top=0.92, bottom=0.34)
    # the axis shows the measured widths (and the reference) with room; "none" sits on top
    measured = results["narrowest"].to_numpy(dtype=float)
    top = 1.25 * float(np.nanmax(np.concatenate([measured[np.isfinite(measured)],
                                                 [reference or 0.0, 0.1]])))
    for index, (bound, group) in enumerate(results.groupby("bound", sort=False)):
        group = group.sort_values("delta")
        colour = COLOURS.get(bound, "tab:gray")
        ok = group[np.isfinite(group["narrowest"])]
        ax.semilogx(ok["delta"], ok["narrowest"], color=colour, marker="o", lw=2,
                    label=f"{bound}: narrowest feasible (measured)")
        ax.semilogx(group["delta"], group["max_width"], color=colour, ls="--", lw=1,
                    label=f"{bound}: 2 max_t reach_t")
        crossing = group[np.isfinite(group["crossing_width"])]
        ax.semilogx(crossing["delta"], crossing["crossing_width"], color=colour, ls=":", lw=1.5,
                    label=f"{bound}: 2 reach at the crossing step")
        none = group[~np.isfinite(group["narrowest"])]
        if len(none):
            cap = float(probes.loc[probes["bound"] == bound, "d_min"].max())
            # one row of markers per bound, so that none hides another's
            ax.scatter(none["delta"], np.full(len(none), (0.97 - 0.04 * index) * top),
                       color=colour,
                       marker="^", s=40, clip_on=False,
                       label=f"{bound}: none up to {cap:g} (drawn at the top)")
    if reference is not None:
        ax.axhline(reference, color="green", lw=1.2)
        ax.text(results["delta"].max(), reference, f" d_min = {reference:g}", color="green",
                va="top", fontsize=8)
        fits = stops_fitting(results, reference)
        ax.set_title("narrowest gap each bound gets through (bisection, noise-free MPC, "
                     "feasible = a verified plan at t = 0)\n"
                     + "; ".join(f"{b}: {t}" for b, t in fits.items()), fontsize=8)
    ax.set_ylim(0, top)
    ax.invert_xaxis()
    ax.set_xlabel("δ (failure probability; smaller to the right)")
    ax.set_ylabel("gap width d_min")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.11))
    note = ("Constraints hold at the time steps (as in the paper): the nominal may cross the "
            "wall between two steps, where the round circles leave more room than d_min, so the "
            "measured width can fall a little below 2 reach at the crossing step.")
    if layout:
        note = f"{note} What width means: {layout_note(layout)}."
    fig.text(0.01, 0.01, note, fontsize=7, wrap=True, va="bottom")
    return save_figure(fig, path)
