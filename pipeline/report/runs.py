"""Runs tables read back for the reports: every ``runs.parquet`` below a directory."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from pipeline.sinks.parquet import read_table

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
    rows["reading"] = rows["cfg.noise.reading"].map(_decoded)
    rows["lipschitz_choice"] = rows["cfg.lipschitz"].map(_decoded).astype(str)
    # the metric tube brings its own L_M: its runs form their own Lipschitz choice
    rows.loc[rows["bound"] == METRIC_BOUND, "lipschitz_choice"] = METRIC
    rows["noisy"] = rows["cfg.sim.noise"].map(_decoded).astype(bool)
    # asked for, not run: a setup error records 0 trajectories
    rows["requested_trajectories"] = rows["cfg.sim.n_trajectories"].map(_decoded).astype(int)
    return rows


def config_value(value):
    """A ``cfg.*`` column's value decoded (they hold the resolved config as JSON text)."""
    return _decoded(value)


def _decoded(value):
    if isinstance(value, str):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value


def feasible(rows: pd.DataFrame) -> pd.Series:
    """Feasibility as Thm 1 defines it: a verified plan at t = 0 (``feasible``); tables
    written before that column existed give the stricter "no fallback at any step"."""
    if "feasible" in rows:
        return rows["feasible"].fillna(rows["feasible_every_step"]).astype(bool)
    return rows["feasible_every_step"].astype(bool)
