"""Golden closed loops: a fresh seeded run of each case equals its committed table within
pipeline.report.golden.TOLERANCE (``make golden`` regenerates the tables on purpose)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from pipeline.report import golden

GOLDEN = Path(__file__).parent / "golden"


# the certified quadrotor fits and certifies its metric first (about 15 s): slow
@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow)
                                  if name == "quadrotor_certified" else name
                                  for name in golden.CASES])
def test_a_fresh_closed_loop_equals_its_golden_table(name):
    committed = pd.read_csv(GOLDEN / f"{name}.csv")
    problems = golden.compare(golden.run_case(name), committed)
    assert not problems, f"{name}: " + "; ".join(problems) + " (make golden if meant)"


def test_the_comparison_catches_a_moved_state_and_a_changed_status():
    table = pd.DataFrame({"t": [0, 1], "x": [0.0, 1.0], "u": [0.5, 0.5],
                          "status": ["solved", "solved"]})
    assert golden.compare(table, table.copy()) == []
    moved = table.copy()
    moved.loc[1, "x"] += 10 * golden.TOLERANCE
    assert "x at t = 1" in golden.compare(moved, table)[0]
    fallback = table.copy()
    fallback.loc[0, "status"] = "fallback"
    assert "status at t = 0" in golden.compare(fallback, table)[0]
