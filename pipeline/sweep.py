"""Gathering a multirun sweep: every job's ``runs.parquet`` into one table (and a recording).

Used as a Hydra callback at the end of a multirun (``hydra.callbacks.gather``, set by
``experiment=feasibility``) and by hand on a sweep directory::

    python -m pipeline.sweep results/sweeps/feasibility_2026-12-13_15-40-00 [--name NAME]

writes ``results/<name>.parquet`` (one row per job) and ``results/<name>.rrd``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.sinks.parquet import read_table, runs_schema, write_table

__all__ = ["GatherCallback", "gather", "required_width", "write_sweep"]


def gather(sweep_dir: str | Path) -> pd.DataFrame:
    """Concatenate the ``runs.parquet`` of every job below ``sweep_dir`` (sorted by job)."""
    paths = sorted(Path(sweep_dir).glob("*/runs.parquet"),
                   key=lambda p: (len(p.parent.name), p.parent.name))
    if not paths:
        raise FileNotFoundError(f"no */runs.parquet below {sweep_dir}")
    frames = []
    for path in paths:
        frame = read_table(path)
        frame.insert(0, "job", path.parent.name)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def required_width(rows: pd.DataFrame) -> pd.DataFrame:
    """Smallest feasible ``d_min`` per (bound, δ): the curve of the paper's Fig. 1(d).

    NaN where no swept ``d_min`` was feasible.
    """
    def smallest(group: pd.DataFrame) -> float:
        feasible = group.loc[group["feasible_every_step"].astype(bool), "d_min"]
        return float(feasible.min()) if len(feasible) else float("nan")

    return (rows.groupby(["bound", "delta"])[["d_min", "feasible_every_step"]]
            .apply(smallest).rename("min_feasible_d_min").reset_index()
            .sort_values(["bound", "delta"], ascending=[True, False]))


def write_sweep(rows: pd.DataFrame, name: str, out_dir: str | Path = "results") -> list[Path]:
    """Write the gathered table, a recording of it and (for a d_min sweep) the figure."""
    out_dir = Path(out_dir)
    table = write_table(rows, out_dir / f"{name}.parquet", _schema(rows), allow_missing=True)
    written = [table, _record(rows, out_dir / f"{name}.rrd", name)]
    if rows["d_min"].nunique() > 1:  # a gap-width sweep: draw Fig. 1(d)
        from pipeline.report import plot_feasibility

        written.append(plot_feasibility(rows, out_dir / f"{name}.png"))
    return written


def _schema(rows: pd.DataFrame):
    import pyarrow as pa

    return pa.schema([pa.field("job", pa.string()), *runs_schema(rows)])


def _record(rows: pd.DataFrame, path: Path, name: str) -> Path:
    """Feasibility, required d_min and mean cost against δ for each bound, on a δ timeline."""
    import rerun as rr

    rec = rr.RecordingStream("erosion-mpc-sweep")
    rec.save(path)
    rec.send_recording_name(name)
    widths = required_width(rows) if "d_min" in rows and rows["d_min"].notna().any() else None
    for bound, group in rows.groupby("bound"):
        for delta, at_delta in group.groupby("delta"):
            # sequence = 100·log10(1/δ): the timeline runs from large to small δ
            rec.set_time("minus_log10_delta_x100", sequence=round(-100.0 * float(np.log10(delta))))
            rec.log(f"sweep/feasible_fraction/{bound}",
                    rr.Scalars(float(at_delta["feasible_every_step"].astype(bool).mean())))
            cost = at_delta["total_cost"].astype(float)
            if cost.notna().any():
                rec.log(f"sweep/mean_cost/{bound}", rr.Scalars(float(cost.mean())))
            if widths is not None:
                width = widths[(widths.bound == bound) & (widths.delta == delta)]
                if len(width) and np.isfinite(width["min_feasible_d_min"].iloc[0]):
                    rec.log(f"sweep/min_feasible_d_min/{bound}",
                            rr.Scalars(float(width["min_feasible_d_min"].iloc[0])))
    rec.flush()
    rec.disconnect()
    return path


try:  # the callback base class; importing it needs hydra only
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object


class GatherCallback(Callback):
    """Hydra callback: gather the sweep's rows when the multirun ends.

    Parameters
    ----------
    name : str
        Name of the gathered table (``results/<name>.parquet``).
    out_dir : str
        Where to write it.
    """

    def __init__(self, name: str = "sweep", out_dir: str = "results") -> None:
        self.name = name
        self.out_dir = out_dir

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            rows = gather(sweep_dir)
        except FileNotFoundError as error:
            print(f"gather: {error}")
            return
        for path in write_sweep(rows, self.name, self.out_dir):
            print(f"gathered {len(rows)} runs of {sweep_dir} into {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Gather a sweep directory's runs.")
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--name", help="table name (default: the sweep directory's name)")
    parser.add_argument("--out-dir", default="results")
    args = parser.parse_args(argv)
    rows = gather(args.sweep_dir)
    for path in write_sweep(rows, args.name or args.sweep_dir.name, args.out_dir):
        print(f"wrote {path}")
    if "d_min" in rows and rows["d_min"].notna().any():
        print(required_width(rows).to_string(index=False))


if __name__ == "__main__":
    main()
