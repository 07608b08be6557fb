"""Golden closed loops: a few seeded runs committed as small tables, to catch a change that
moves a closed loop (a regression test of the whole pipeline, not of one function).

Each case is one seeded noisy closed loop of a packaged scenario, stored as a CSV of its
states, inputs and step statuses (``tests/golden/NAME.csv``). ``tests/test_golden.py``
runs each case afresh and compares it with its table within :data:`TOLERANCE`;
``make golden`` (``python -m pipeline.report.golden --out tests/golden``) regenerates them,
on purpose, when a change is meant to move them.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.assemble import build_controller_factory, build_model
from pipeline.compose import compose_raw
from pipeline.config import parse
from pipeline.sim.rollout import closed_loop

__all__ = ["CASES", "TOLERANCE", "compare", "main", "run_case"]

#: name -> the overrides of its run (all seeded; noise on)
CASES: dict[str, tuple[str, ...]] = {
    "unicycle_rti": ("scenario=unicycle_gap",),
    "unicycle_horizon_40": ("scenario=unicycle_gap", "T=60", "mpc.horizon=40"),
    "quadrotor_daqp": ("scenario=quadrotor_obstacle", "T=150"),
    "unicycle_lookahead": ("scenario=unicycle_lookahead_gap",),
    "quadrotor_certified": ("scenario=quadrotor_certified", "T=150",
                            "bound.metric.cache=null"),
}
#: States and inputs must agree to this (absolute); statuses exactly. Clarabel's and DAQP's
#: answers are reproducible to the last bits on one machine; across machines a few ulps in a
#: solve could grow along a closed loop, which the tolerance allows for.
TOLERANCE = 1e-6


def run_case(name: str) -> pd.DataFrame:
    """The case's closed loop as a table: t, the state, the input and the step status."""
    cfg = parse(compose_raw(*CASES[name]))
    model = build_model(cfg)
    controller = build_controller_factory(cfg, model)()
    controller.reset()
    loop = closed_loop(model.system, controller, model.noise, cfg.closed_loop_scenario.start, cfg.T,
                       np.random.default_rng(cfg.seed))
    rows: dict[str, Any] = {"t": np.arange(cfg.T)}
    for i, state in enumerate(model.system.state_names):
        rows[state] = loop.X[:-1, i]
    for i, name_u in enumerate(model.system.input_names):
        rows[name_u] = loop.u[:, i]
    rows["status"] = [str(step.status) for step in loop.steps]
    return pd.DataFrame(rows)


def compare(fresh: pd.DataFrame, golden: pd.DataFrame) -> list[str]:
    """What differs between a fresh run and its golden table (empty: they agree)."""
    problems = []
    if list(fresh.columns) != list(golden.columns) or len(fresh) != len(golden):
        return [f"shape: {list(fresh.columns)} x {len(fresh)} against "
                f"{list(golden.columns)} x {len(golden)}"]
    numeric = [c for c in fresh.columns if c not in ("t", "status")]
    gap = np.abs(fresh[numeric].to_numpy() - golden[numeric].to_numpy())
    if gap.max() > TOLERANCE:
        t, column = np.unravel_index(np.argmax(gap), gap.shape)
        problems.append(f"{numeric[column]} at t = {t} differs by {gap.max():.3g} "
                        f"(tolerance {TOLERANCE})")
    moved = np.flatnonzero(fresh["status"].to_numpy() != golden["status"].to_numpy())
    if moved.size:
        problems.append(f"status at t = {moved[0]}: {fresh['status'].iloc[moved[0]]} against "
                        f"{golden['status'].iloc[moved[0]]}")
    return problems


def main(argv: list[str] | None = None) -> None:
    """Regenerate every golden table into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        table = run_case(name)
        path = args.out / f"{name}.csv"
        table.to_csv(path, index=False, float_format="%.17g")
        print(f"wrote {path} ({len(table)} steps)")


if __name__ == "__main__":
    main()
