"""Gathering a multirun sweep: every finished job's ``runs.parquet`` into one table.

:mod:`pipeline.sweep` runs this at the end of a multirun (a Hydra callback) or by hand on a
sweep directory, and writes the table, its recording and its figure.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline.sinks.parquet import read_table, thm1_feasible
from pipeline.tasks import jobstore

__all__ = ["gather", "required_width", "summary", "sweep_status"]


def gather(sweep_dir: str | Path, status: dict[str, list] | None = None) -> pd.DataFrame:
    """The rows of every finished job below ``sweep_dir`` (sorted by job).

    A job counts when its results are complete and unaltered (``done.json``, checked against
    the files' SHA-256: :mod:`pipeline.tasks.jobstore`) or when it recorded an error row; a job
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
    result: dict[str, list] = {"complete": [], "failed": [], "incomplete": []}
    jobs = sorted((p for p in Path(sweep_dir).iterdir() if p.is_dir() and p.name.isdigit()),
                  key=lambda p: int(p.name))
    for job_dir in jobs:
        marker = jobstore.read_marker(job_dir)
        complete = marker is not None and jobstore.is_complete(job_dir, marker["config_hash"])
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
    rows = rows.copy()
    # Thm 1: a verified plan at t = 0 (older tables: no fallback at any step)
    rows["thm1_feasible"] = thm1_feasible(rows)

    def smallest(group: pd.DataFrame) -> float:
        ok = group.loc[group["thm1_feasible"], "d_min"]
        return float(ok.min()) if len(ok) else float("nan")

    return (rows.groupby(["bound", "delta"])[["d_min", "thm1_feasible"]]
            .apply(smallest).rename("min_feasible_d_min").reset_index()
            .sort_values(["bound", "delta"], ascending=[True, False]))
