"""Gathering a multirun sweep into one table, its recording and (a d_min sweep) its figure.

Used as a Hydra callback at the end of a multirun (``hydra.callbacks.gather``, set by
``experiment=feasibility``) and by hand on a sweep directory::

    python -m pipeline.sweep results/sweeps/feasibility_2026-12-13_15-40-00 [--name NAME]

writes ``results/<name>.parquet`` (one row per job) and ``results/<name>.rrd``. The gathering
itself is :mod:`pipeline.tasks.gather`; this entry module only wires it to Hydra and the sinks.

The shards of a split Monte Carlo (``sim.shards``) are merged the same way, by
:class:`ShardMergeCallback` (``hydra.callbacks.shards``, always on: it does nothing in a
sweep without shards) or by hand::

    python -m pipeline.sweep --merge-shards results/sweeps/2026-12-16_10-00-00
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pandas as pd
from hydra.experimental.callback import Callback

from pipeline.report.plots import plot_feasibility
from pipeline.sinks.parquet import sweep_schema, write_table
from pipeline.sinks.rerun import log_sweep
from pipeline.tasks.gather import gather, required_width, summary, sweep_status
from pipeline.tasks.shards import merge_sweep

__all__ = ["GatherCallback", "ShardMergeCallback", "main", "merge_shards", "write_sweep"]


def write_sweep(rows: pd.DataFrame, name: str, out_dir: str | Path = "results") -> list[Path]:
    """Write the gathered table, a recording of it and (for a d_min sweep) the figure."""
    out_dir = Path(out_dir)
    table = write_table(rows, out_dir / f"{name}.parquet", sweep_schema(rows),
                        allow_missing=True)
    # failed jobs stay in the table (with their status and message), not in the curves
    ok = rows[rows["status"].fillna("ok") == "ok"] if "status" in rows else rows
    widths = required_width(ok) if "d_min" in ok and ok["d_min"].notna().any() else None
    written = [table, log_sweep(ok, out_dir / f"{name}.rrd", name, widths)]
    if ok["d_min"].nunique() > 1:  # a gap-width sweep: draw Fig. 1(d)
        written.append(plot_feasibility(ok, out_dir / f"{name}.png"))
    return written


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
        """Gather every finished job of the sweep directory and write the results."""
        sweep_dir = Path(config.hydra.sweep.dir)
        status = sweep_status(sweep_dir)
        try:
            rows = gather(sweep_dir, status)
        except FileNotFoundError as error:
            print(f"gather: {error}")
            return
        for path in write_sweep(rows, self.name, self.out_dir):
            print(f"gathered {len(rows)} runs of {sweep_dir} into {path}")
        print(summary(status))


def merge_shards(sweep_dir: str | Path) -> int:
    """Merge the complete shard groups of a sweep and say what was done; returns how many
    runs still miss shards."""
    results = merge_sweep(sweep_dir)
    for group, outcome in results:
        if isinstance(outcome, str):
            print(f"shards of {group.name}: {outcome}")
        else:
            print(f"merged {group.shards} shards of {group.name} into {outcome[0].parent}")
    return sum(bool(group.missing) for group, _ in results)


class ShardMergeCallback(Callback):
    """Hydra callback: merge the shards of every split Monte Carlo when the multirun ends."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        """Merge what is complete; runs missing shards are listed (re-run to finish)."""
        merge_shards(Path(config.hydra.sweep.dir))


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.sweep SWEEP_DIR [--name NAME] [--out-dir DIR] [--merge-shards]``."""
    parser = argparse.ArgumentParser(description="Gather a sweep directory's runs.")
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--name", help="table name (default: the sweep directory's name)")
    parser.add_argument("--out-dir", default="results")
    parser.add_argument("--merge-shards", action="store_true",
                        help="merge the shards of split Monte Carlo runs instead (exit 1 if "
                             "some run still misses shards)")
    args = parser.parse_args(argv)
    if args.merge_shards:
        raise SystemExit(1 if merge_shards(args.sweep_dir) else 0)
    status = sweep_status(args.sweep_dir)
    rows = gather(args.sweep_dir, status)
    for path in write_sweep(rows, args.name or args.sweep_dir.name, args.out_dir):
        print(f"wrote {path}")
    print(summary(status))
    if "d_min" in rows and rows["d_min"].notna().any():
        print(required_width(rows).to_string(index=False))


if __name__ == "__main__":
    main()
