"""Runs tables read back for the reports: every ``runs.parquet`` below a directory."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from pipeline.sinks.parquet import read_table, thm1_feasible

__all__ = ["METRIC", "METRIC_BOUND", "config_value", "feasible", "load_runs"]

METRIC = "metric"  # the Lipschitz choice of liu_metric runs
#: The bound of the contraction-metric tube, as the runs tables name it.
METRIC_BOUND = "liu_metric"


def load_runs(root: str | Path) -> pd.DataFrame:
    """Every ``runs.parquet`` below ``root``, one row per run, with its directory."""
    paths = sorted(Path(root).rglob("runs.parquet"))
    if not paths:
        raise FileNotFoundError(f"no runs.parquet below {root}")
    frames = []
    for path in paths:
        frame = read_table(path)
        frame.insert(0, "run_dir", str(path.parent))
        frames.append(frame)
    rows = pd.concat(frames, ignore_index=True)
    # the cfg.* columns hold the resolved config values as JSON text
    rows["reading"] = rows["cfg.noise.reading"].map(config_value)
    rows["lipschitz_choice"] = rows["cfg.lipschitz"].map(config_value).astype(str)
    # the metric tube brings its own L_M: its runs form their own Lipschitz choice
    rows.loc[rows["bound"] == METRIC_BOUND, "lipschitz_choice"] = METRIC
    rows["noisy"] = rows["cfg.sim.noise"].map(config_value).astype(bool)
    # asked for, not run: a setup error records 0 trajectories
    rows["requested_trajectories"] = rows["cfg.sim.n_trajectories"].map(config_value).astype(int)
    return rows


def config_value(value):
    """A ``cfg.*`` column's value decoded (they hold the resolved config as JSON text)."""
    if isinstance(value, str):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value


#: Feasibility as Thm 1 defines it, per runs row (:func:`pipeline.sinks.parquet.thm1_feasible`).
feasible = thm1_feasible
