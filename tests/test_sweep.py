"""A real Hydra multirun (joblib launcher) and the gathering of its rows."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.sinks.parquet import RUNS_SCHEMA
from pipeline.sinks.rerun import recorded_entity_paths
from pipeline.tasks.gather import gather, required_width

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_feasibility_multirun_is_gathered(tmp_path):
    sweep_dir, out_dir = tmp_path / "sweep", tmp_path / "results"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    result = subprocess.run(
        [sys.executable, "-m", "pipeline.run", "-m", "experiment=feasibility",
         "bound=liu,kohler", "delta=1e-2", "scenario.d_min=0.8,1.04",
         f"hydra.sweep.dir={sweep_dir}", f"hydra.callbacks.gather.out_dir={out_dir}"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    table = out_dir / "feasibility.parquet"
    assert f"gathered 4 runs of {sweep_dir} into {table}" in result.stdout
    schema = pq.read_schema(table).remove_metadata()
    assert schema.names[0] == "job" and schema.names[1:len(RUNS_SCHEMA) + 1] == RUNS_SCHEMA.names
    rows = gather(sweep_dir)
    assert len(rows) == 4 and sorted(rows["job"]) == ["0", "1", "2", "3"]
    assert set(zip(rows["bound"], rows["d_min"], strict=True)) == {
        ("liu", 0.8), ("liu", 1.04), ("kohler", 0.8), ("kohler", 1.04)}
    # the paper's claim at this δ: ours feasible through the gap, the per-time bound not
    feasible = dict(zip(zip(rows["bound"], rows["d_min"], strict=True),
                        rows["feasible_every_step"], strict=True))
    assert feasible[("liu", 1.04)] and not feasible[("kohler", 1.04)]
    widths = required_width(rows).set_index("bound")
    assert widths.loc["liu", "min_feasible_d_min"] == 0.8
    paths = recorded_entity_paths(out_dir / "feasibility.rrd")
    assert {"sweep/feasible_fraction/liu", "sweep/feasible_fraction/kohler"} <= paths
