"""The closed-loop figures are produced from run directories, and the sweep figure too."""

from __future__ import annotations

import pytest

from pipeline import config
from pipeline.compose import compose_raw
from pipeline.report.figures import main as figures_main
from pipeline.sinks.parquet import (
    STEPS_SCHEMA,
    TRAJECTORIES_SCHEMA,
    runs_schema,
    write_table,
)
from pipeline.tasks.closed_loop import run_closed_loop


def write_run(directory, *overrides):
    result = run_closed_loop(config.parse(compose_raw("scenario=unicycle_gap", *overrides)), {})
    write_table(result.runs, directory / "runs.parquet", runs_schema(result.runs))
    write_table(result.steps, directory / "steps.parquet", STEPS_SCHEMA)
    write_table(result.trajectories, directory / "trajectories.parquet", TRAJECTORIES_SCHEMA)
    return directory


@pytest.mark.slow
def test_closed_loop_figures(tmp_path, capsys):
    mpc = write_run(tmp_path / "mpc", "sim.n_trajectories=2")
    stabiliser = write_run(tmp_path / "stab", "sim.controller=stabiliser",
                           "sim.n_trajectories=30")
    out = tmp_path / "figures"
    figures_main(["--mpc", str(mpc), "--stabiliser", str(stabiliser), "--out", str(out)])
    printed = capsys.readouterr().out
    for name in ("trajectories", "costs", "stabiliser"):
        path = out / f"unicycle_{name}.png"
        assert path.stat().st_size > 20_000, name
        assert f"wrote {path}" in printed
