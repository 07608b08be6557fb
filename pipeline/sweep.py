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

__all__ = ["GatherCallback", "gather", "required_width", "summary", "sweep_status", "write_sweep"]


def gather(sweep_dir: str | Path, status: dict[str, list] | None = None) -> pd.DataFrame:
    """The rows of every finished job below ``sweep_dir`` (sorted by job).

    A job counts when its results are complete and unaltered (``done.json``, checked against
    the files' SHA-256: :mod:`pipeline.jobstore`) or when it recorded an error row; a job
    killed mid-write is left out. ``status`` is :func:`sweep_status` of the directory, if the
    caller has it already (it hashes every file).
    """
    status = status if status is not None else sweep_status(sweep_dir)
    finished = status["complete"] + [job for job, _, _ in status["failed"]
                                      if job not in status["complete"]]
    if not finished:
        raise FileNotFoundError(f"no finished job (*/runs.parquet) below {sweep_dir}")
    frames = []
    for job in sorted(finished, key=lambda j: (len(j), j)):
        frame = read_table(Path(sweep_dir) / job / "runs.parquet")
        frame.insert(0, "job", job)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def sweep_status(sweep_dir: str | Path) -> dict[str, list]:
    """Which jobs of a sweep finished, failed or are incomplete.

    Returns ``{"complete": [job, ...], "failed": [(job, status, message), ...],
    "incomplete": [job, ...]}``; "failed" lists jobs whose row records a failure (an invalid
    value is complete and failed; a raised error is failed and will be retried).
    """
    from pipeline import jobstore

    result: dict[str, list] = {"complete": [], "failed": [], "incomplete": []}
    jobs = sorted((p for p in Path(sweep_dir).iterdir() if p.is_dir() and p.name.isdigit()),
                  key=lambda p: int(p.name))
    for job_dir in jobs:
        marker = jobstore.read_marker(job_dir)
        complete = bool(marker) and jobstore.is_complete(job_dir, marker["config_hash"])
        runs = job_dir / "runs.parquet"
        row_status, message = "", ""
        if runs.is_file():
            try:
                row = read_table(runs).iloc[0]
                row_status, message = str(row.get("status") or "ok"), str(row.get("error") or "")
            except Exception:  # an unreadable table: the job is incomplete
                pass
        if complete:
            result["complete"].append(job_dir.name)
        if row_status not in ("", "ok") and (complete or row_status == "error"):
            result["failed"].append((job_dir.name, row_status, message))
        elif not complete:
            result["incomplete"].append(job_dir.name)
    return result


def summary(status: dict[str, list]) -> str:
    """One paragraph for the end of a sweep: counts, failures with their messages."""
    lines = [f"{len(status['complete'])} jobs complete, {len(status['failed'])} failed, "
             f"{len(status['incomplete'])} incomplete"]
    lines += [f"  job {job}: {state}: {message}" for job, state, message in status["failed"]]
    if status["incomplete"]:
        lines.append(f"  incomplete (re-run the sweep with the same hydra.sweep.dir to finish "
                     f"them): {', '.join(status['incomplete'])}")
    return "\n".join(lines)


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
    # failed jobs stay in the table (with their status and message), not in the curves
    ok = rows[rows["status"].fillna("ok") == "ok"] if "status" in rows else rows
    written = [table, _record(ok, out_dir / f"{name}.rrd", name)]
    if ok["d_min"].nunique() > 1:  # a gap-width sweep: draw Fig. 1(d)
        from pipeline.report import plot_feasibility

        written.append(plot_feasibility(ok, out_dir / f"{name}.png"))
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
        status = sweep_status(sweep_dir)
        try:
            rows = gather(sweep_dir, status)
        except FileNotFoundError as error:
            print(f"gather: {error}")
            return
        for path in write_sweep(rows, self.name, self.out_dir):
            print(f"gathered {len(rows)} runs of {sweep_dir} into {path}")
        print(summary(status))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Gather a sweep directory's runs.")
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--name", help="table name (default: the sweep directory's name)")
    parser.add_argument("--out-dir", default="results")
    args = parser.parse_args(argv)
    status = sweep_status(args.sweep_dir)
    rows = gather(args.sweep_dir, status)
    for path in write_sweep(rows, args.name or args.sweep_dir.name, args.out_dir):
        print(f"wrote {path}")
    print(summary(status))
    if "d_min" in rows and rows["d_min"].notna().any():
        print(required_width(rows).to_string(index=False))


if __name__ == "__main__":
    main()
