"""The Slurm launcher against a real Slurm (``make test-slurm``: a one-node cluster on this
machine, ``tests/slurm/cluster.sh``). Skipped where no Slurm controller answers."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pipeline.sinks.parquet import read_table
from pipeline.tasks.gather import sweep_status

REPO = Path(__file__).resolve().parent.parent


def _slurm_answers() -> bool:
    if shutil.which("sinfo") is None:
        return False
    try:
        return subprocess.run(["sinfo", "-h"], capture_output=True, timeout=10).returncode == 0
    except subprocess.TimeoutExpired:
        return False


pytestmark = [pytest.mark.slurm,
              pytest.mark.skipif(not _slurm_answers(), reason="no Slurm controller answers "
                                 "(make test-slurm starts one)")]

#: A short noisy unicycle Monte Carlo, as in tests/test_shards.py
MONTE_CARLO = ("scenario=unicycle_gap", "T=30", "mpc.horizon=10", "sim.n_trajectories=9",
               "sim.record_trajectories=3", "seed=11")
FEASIBILITY = ("experiment=feasibility", "bound=liu,kohler", "delta=0.1,0.01",
               "scenario.d_min=1.04")


def _pipeline(*args: str, cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.run", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _slurm(sweep: Path, *extra: str) -> tuple[str, ...]:
    return ("hydra/launcher=slurm", "hydra.launcher.poll_s=1", f"hydra.sweep.dir={sweep}",
            *extra)


def test_a_sharded_monte_carlo_through_slurm_merges_into_the_single_run(tmp_path):
    single = _pipeline(*MONTE_CARLO, f"hydra.run.dir={tmp_path / 'single'}", cwd=tmp_path)
    assert single.returncode == 0, single.stderr[-2000:]
    sweep = tmp_path / "sweep"
    split = _pipeline("-m", *MONTE_CARLO, "sim.shards=3", "sim.shard=range(0,3)",
                      *_slurm(sweep), cwd=tmp_path)
    assert split.returncode == 0, split.stderr[-2000:]
    assert "slurm: 3 jobs submitted, 0 already complete" in split.stdout
    merged = next((sweep / "merged").iterdir())
    a = read_table(tmp_path / "single" / "trajectories.parquet")
    b = read_table(merged / "trajectories.parquet")
    timing = ["solve_time_median"]
    pd.testing.assert_frame_equal(a.drop(columns=timing), b.drop(columns=timing))
    # resubmitted: nothing is queued, the merge is already there
    again = _pipeline("-m", *MONTE_CARLO, "sim.shards=3", "sim.shard=range(0,3)",
                      *_slurm(sweep), cwd=tmp_path)
    assert "slurm: 0 jobs submitted, 3 already complete" in again.stdout
    assert "already merged" in again.stdout


def _pending_tasks(array_id: str) -> list[str]:
    out = subprocess.run(["squeue", "-h", "-r", "-t", "PENDING", "-o", "%i"],
                         capture_output=True, text=True).stdout.split()
    return [task for task in out if task.startswith(f"{array_id}_")]


def _newest_array() -> str | None:
    out = subprocess.run(["squeue", "-h", "-r", "-o", "%F"], capture_output=True,
                         text=True).stdout.split()
    return max(out, key=int) if out else None


def test_a_sweep_through_slurm_survives_a_cancelled_task_and_resumes(tmp_path):
    reference = _pipeline("-m", *FEASIBILITY, "hydra/launcher=basic",
                          f"hydra.sweep.dir={tmp_path / 'basic'}",
                          f"hydra.callbacks.gather.out_dir={tmp_path / 'basic_out'}",
                          cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr[-2000:]
    sweep, out = tmp_path / "sweep", tmp_path / "out"
    # two cores per task on a two-core node: one task runs, the others wait in the queue
    command = [sys.executable, "-m", "pipeline.run", "-m", *FEASIBILITY,
               *_slurm(sweep, "hydra.launcher.cpus_per_task=2", "hydra.launcher.gone_grace_s=5"),
               f"hydra.callbacks.gather.out_dir={out}"]
    process = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    cancelled = None
    deadline = time.monotonic() + 120
    while cancelled is None and time.monotonic() < deadline:
        array = _newest_array()
        pending = _pending_tasks(array) if array else []
        if pending:
            cancelled = max(pending, key=lambda task: int(task.split("_")[1]))
            subprocess.run(["scancel", cancelled], check=True)
        time.sleep(0.2)
    assert cancelled is not None, "no task was ever pending"
    stdout, _ = process.communicate(timeout=900)  # the launcher does not wait forever
    assert process.returncode == 0, stdout[-2000:]
    lost = cancelled.split("_")[1]
    assert f"slurm: job #{lost} ended without a result (CANCELLED" in stdout
    assert "3 jobs complete, 0 failed" in stdout  # the lost job never started: no directory
    # kill-and-rerun resumes: only the lost job is submitted again
    again = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stdout[-2000:]
    assert "slurm: 1 jobs submitted, 3 already complete" in again.stdout
    assert sweep_status(sweep)["complete"] == ["0", "1", "2", "3"]
    # the same rows and job keys as the sweep run in this process
    columns = ["bound", "delta", "feasible_every_step", "max_radius", "config_hash"]
    slurm_rows = pd.read_parquet(out / "feasibility.parquet")[columns]
    basic_rows = pd.read_parquet(tmp_path / "basic_out" / "feasibility.parquet")[columns]
    pd.testing.assert_frame_equal(slurm_rows, basic_rows)
