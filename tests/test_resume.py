"""Sweeps that survive faults: kill and resume, tampered results, failures kept local."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pipeline.provenance import code_version
from pipeline.tasks import jobstore
from pipeline.tasks.gather import sweep_status

REPO = Path(__file__).resolve().parent.parent


def sweep_command(sweep_dir: Path, out_dir: Path, deltas: str) -> list[str]:
    # noise-free feasibility jobs, one at a time (n_jobs=1) so that a kill lands between jobs
    # or inside one, never in a pool's bookkeeping
    return [sys.executable, "-m", "pipeline.run", "-m", "experiment=feasibility",
            "hydra.launcher.n_jobs=1", "bound=liu", f"delta={deltas}", "scenario.d_min=1.04",
            f"hydra.sweep.dir={sweep_dir}", f"hydra.callbacks.gather.out_dir={out_dir}"]


def run(command: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)


def gathered(out_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(out_dir / "feasibility.parquet")


@pytest.mark.slow
def test_a_sweep_with_one_invalid_value_finishes_the_others_and_reports_it(tmp_path):
    done = run(sweep_command(tmp_path / "sweep", tmp_path, "0.1,1.5,0.01"))
    assert done.returncode == 0, done.stderr[-2000:]
    rows = gathered(tmp_path)
    assert rows["status"].tolist() == ["ok", "invalid_config", "ok"]
    bad = rows.iloc[1]
    assert bad["error"] == "delta = 1.5 is invalid: allowed a number in (0, 1)"
    assert rows.loc[[0, 2], "feasible_every_step"].astype(bool).all()
    assert "3 jobs complete, 1 failed, 0 incomplete" in done.stdout
    assert "job 1: invalid_config: delta = 1.5" in done.stdout


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_exactly_one_complete_row_per_job(tmp_path):
    sweep, deltas = tmp_path / "sweep", "0.1,0.05,0.02,0.01,0.005"
    command = sweep_command(sweep, tmp_path, deltas)
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list(sweep.glob("*/done.json"))) < 2:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)  # the launcher and whatever it runs
    process.wait()
    before = sweep_status(sweep)
    assert len(before["complete"]) >= 2 and len(before["complete"]) < 5
    assert not (tmp_path / "feasibility.parquet").exists()  # the sweep never ended

    again = run(command)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout.count("skip:") == len(before["complete"])
    rows = gathered(tmp_path)
    assert len(rows) == 5 and rows["config_hash"].is_unique
    assert sorted(rows["delta"]) == sorted(float(d) for d in deltas.split(","))
    assert (rows["status"] == "ok").all()
    assert sweep_status(sweep) == {"complete": ["0", "1", "2", "3", "4"], "failed": [],
                                   "incomplete": []}


@pytest.mark.slow
def test_tampered_or_truncated_results_are_recomputed_not_trusted(tmp_path):
    sweep = tmp_path / "sweep"
    command = sweep_command(sweep, tmp_path, "0.1,0.01,0.001")
    assert run(command).returncode == 0
    costs = gathered(tmp_path)["total_cost"].tolist()
    steps = sweep / "1" / "steps.parquet"
    steps.write_bytes(steps.read_bytes()[:100])  # truncated
    runs = sweep / "2" / "runs.parquet"
    data = bytearray(runs.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte
    runs.write_bytes(bytes(data))
    assert not jobstore.is_complete(sweep / "1", jobstore.read_marker(sweep / "1")["config_hash"])

    again = run(command)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout.count("skip:") == 1  # only job 0 was intact
    assert gathered(tmp_path)["total_cost"].tolist() == costs  # recomputed, same answers
    assert sweep_status(sweep)["complete"] == ["0", "1", "2"]


def _launcher_sweep(tmp_path: Path, launcher: str) -> pd.DataFrame:
    command = sweep_command(tmp_path / "sweep", tmp_path, "0.1,0.01")
    command[command.index("hydra.launcher.n_jobs=1")] = f"hydra/launcher={launcher}"
    done = run(command)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "2 jobs complete, 0 failed, 0 incomplete" in done.stdout
    return gathered(tmp_path)


@pytest.mark.slow
def test_a_sweep_runs_through_submitits_local_executor(tmp_path):
    rows = _launcher_sweep(tmp_path, "local")
    assert rows["status"].tolist() == ["ok", "ok"] and rows["feasible_every_step"].all()


def test_a_sweep_runs_through_ray_on_a_local_instance(tmp_path):
    import importlib.util


    if importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        pytest.skip("hydra-ray-launcher is not installed (docs/mpc.md: past one machine)")
    rows = _launcher_sweep(tmp_path, "ray_local")
    assert rows["status"].tolist() == ["ok", "ok"] and rows["feasible_every_step"].all()


def test_the_job_key_changes_with_the_config_and_the_code_not_with_force():
    raw = {"seed": 0, "delta": 1e-3, "force": False}
    key = jobstore.config_hash(raw, code="a")
    assert jobstore.config_hash({**raw, "force": True}, code="a") == key
    assert jobstore.config_hash({**raw, "seed": 1}, code="a") != key
    assert jobstore.config_hash(raw, code="b") != key
    assert len(code_version()) == 16


@pytest.mark.slow
def test_a_job_whose_solver_raises_is_recorded_and_retried_while_the_others_finish(tmp_path):
    command = sweep_command(tmp_path / "sweep", tmp_path, "0.1")
    # a non-boolean Clarabel setting makes the solver set-up raise inside that job only
    command.append("mpc.solver_options.iterative_refinement_enable=false,not_a_bool")
    done = run(command)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = gathered(tmp_path)
    assert rows["status"].tolist() == ["ok", "error"]
    assert rows["error"].iloc[1].startswith("TypeError")
    status = sweep_status(tmp_path / "sweep")
    assert status["complete"] == ["0"] and [f[:2] for f in status["failed"]] == [("1", "error")]
    assert "1 jobs complete, 1 failed, 0 incomplete" in done.stdout
    again = run(command)  # the failed job is tried again, the complete one skipped
    assert again.stdout.count("skip:") == 1
