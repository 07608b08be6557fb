"""The robots' table (pipeline/report/robots.py) from real runs of the ledge scenario: a
noise-free closed loop and a small Monte Carlo through the command line, then the row's own
certificate and tube comparison."""

from __future__ import annotations

import subprocess
import sys

import pytest

from pipeline.report.robots import robot_row, robots_markdown

FAST_SYNTHESIS = ("bound.budget=5000", "bound.metric.conditions=[100]", "bound.refits=2",
                  "bound.metric.tol=1e-3")


@pytest.mark.slow
def test_a_robot_row_comes_from_its_runs_and_its_own_certificate(tmp_path):
    cache = f"bound.metric.cache={tmp_path / 'cache'}"
    for name, extra in (("ledge_nominal", ("sim.noise=false",)),
                        ("ledge_mpc", ("sim.n_trajectories=4", "sim.workers=1"))):
        subprocess.run([sys.executable, "-m", "pipeline.run", "scenario=cartpole_ledge",
                        *FAST_SYNTHESIS, cache, *extra, f"hydra.run.dir={tmp_path / name}"],
                       check=True, capture_output=True, text=True)
    row = robot_row("ledge", "cartpole_ledge", tmp_path, extra=FAST_SYNTHESIS)
    assert row.L_M < 1.0 and row.condition <= 100.0 + 1e-6 and row.seconds > 0
    assert "theta ∈ [-0.15, 0.15]" in row.region
    # the sound tube is above the Monte Carlo's quantile of the same error, in the same norm
    assert row.r_T > row.quantile > 0
    assert row.feasible and row.every_step and row.fallbacks == 0
    assert (row.safe, row.held, row.n) == (4, 4, 4)
    table = robots_markdown([row])
    assert "| ledge (`cartpole_ledge`) |" in table and "4 / 4 [" in table


def test_the_committed_table_is_its_kept_rows():
    """results/robots.md is what results/robots.json's rows render to (--only recomputes some
    rows and keeps the others from it), machine line aside."""
    from pathlib import Path

    from pipeline.report.robots import ROBOTS, load_rows

    root = Path(__file__).resolve().parents[1] / "results"
    rows = load_rows(root / "robots.json")
    assert list(rows) == list(ROBOTS)
    table = robots_markdown(list(rows.values()), where="WHERE")
    committed = (root / "robots.md").read_text()
    assert table.split("\n\n")[0] == committed.split("\n\n")[0]


def test_only_refuses_without_the_kept_rows(tmp_path, capsys):
    from pipeline.report.robots import main

    with pytest.raises(SystemExit):
        main([str(tmp_path), "--out", str(tmp_path / "robots.md"), "--only", "cartpole"])
    assert "no kept row for" in capsys.readouterr().err
