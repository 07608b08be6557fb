"""A Monte Carlo split into shards merges into the run a single job gives."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from pipeline.errors import ParameterError
from pipeline.sinks.parquet import read_table
from pipeline.tasks import jobstore

#: A short noisy unicycle Monte Carlo: 9 trajectories, split 2 ways (4 + 5)
RUN = ("scenario=unicycle_gap", "T=30", "mpc.horizon=10", "sim.n_trajectories=9",
       "sim.record_trajectories=3", "seed=11")
#: The measured solve times differ between any two runs; everything else must not
TIMING = ["solve_time_median"]


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.run", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_shards_merge_into_the_trajectories_of_a_single_run(tmp_path):
    single = _run(*RUN, f"hydra.run.dir={tmp_path / 'single'}", cwd=tmp_path)
    assert single.returncode == 0, single.stderr
    sweep = tmp_path / "sweep"
    split = _run("-m", *RUN, "sim.shards=2", "sim.shard=0,1", f"hydra.sweep.dir={sweep}",
                 "hydra/launcher=basic", cwd=tmp_path)
    assert split.returncode == 0, split.stderr
    merged = next((sweep / "merged").iterdir())  # one run merged (its name: the overrides)
    a = read_table(tmp_path / "single" / "trajectories.parquet")
    b = read_table(merged / "trajectories.parquet")
    assert len(b) == 9 and b["trajectory"].tolist() == list(range(9))
    pd.testing.assert_frame_equal(a.drop(columns=TIMING), b.drop(columns=TIMING))
    # the runs row: same numbers, and the single run's config hash
    runs_a = read_table(tmp_path / "single" / "runs.parquet").iloc[0]
    runs_b = read_table(merged / "runs.parquet").iloc[0]
    for column in ("safety_rate", "coverage_rate", "fallback_count", "total_cost",
                   "min_clearance_actual", "deterministic_cost", "cfg.sim.shards"):
        assert runs_a[column] == runs_b[column], column
    assert runs_b["config_hash"] == jobstore.read_marker(tmp_path / "single")["config_hash"]
    steps_a = read_table(tmp_path / "single" / "steps.parquet")
    steps_b = read_table(merged / "steps.parquet")
    assert steps_a["status"].equals(steps_b["status"])
    assert (merged / "recording.rrd").is_file()
    # a second pass finds every shard done and the merge complete: nothing is recomputed
    again = _run("-m", *RUN, "sim.shards=2", "sim.shard=0,1", f"hydra.sweep.dir={sweep}",
                 "hydra/launcher=basic", cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.count("skip:") == 2
    assert "already merged" in again.stdout


@pytest.mark.slow
def test_a_missing_shard_is_reported_and_the_rest_kept(tmp_path):
    sweep = tmp_path / "sweep"
    run = _run("-m", *RUN, "sim.shards=3", "sim.shard=0,2", f"hydra.sweep.dir={sweep}",
               "hydra/launcher=basic", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "shards [1] of 3 missing" in run.stdout
    assert not (sweep / "merged").exists()
    merge = subprocess.run([sys.executable, "-m", "pipeline.sweep", "--merge-shards",
                            str(sweep)], capture_output=True, text=True, cwd=tmp_path)
    assert merge.returncode == 1 and "missing" in merge.stdout


@pytest.mark.parametrize("override, field", [
    ("sim.shards=0", "sim.shards"), ("sim.shards=10", "sim.shards"),
    ("sim.shard=2", "sim.shard"), ("sim.shard=-1", "sim.shard")])
def test_bad_shard_settings_name_the_field(load_config, override, field):
    with pytest.raises(ParameterError) as info:
        load_config(*RUN, "sim.shards=2", override)
    assert info.value.field == field


@pytest.mark.slow
def test_shards_partition_the_trajectories(load_config):
    for n, k in ((9, 2), (10, 3), (5, 5), (7, 1)):
        blocks = [load_config(*RUN, f"sim.n_trajectories={n}", f"sim.shards={k}",
                              f"sim.shard={s}").shard_indices for s in range(k)]
        assert [i for block in blocks for i in block] == list(range(n))
