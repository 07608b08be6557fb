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
    raw = compose_raw("scenario=unicycle_gap", *overrides)
    # with the cfg.* columns a run writes (the figures read the goal and X_f from them)
    result = run_closed_loop(config.parse(raw), config.flatten(raw))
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


def test_the_figures_mark_the_goal_and_terminal_set_of_the_run(tmp_path):
    """The figures read the goal and the terminal radius from the runs row's cfg.* columns: a
    renamed column would drop them silently."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.report.figures import _draw_obstacles, _load

    run, _, _ = _load(write_run(tmp_path / "mpc", "T=3", "mpc.horizon=3"))
    figure, ax = plt.subplots()
    _draw_obstacles(ax, run)
    labels = {line.get_label() for line in ax.get_lines()}
    plt.close(figure)
    assert {"goal", "terminal set"} <= labels
