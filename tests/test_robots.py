"""The robots' table (pipeline/report/robots.py) from real runs of the ledge scenario: a
noise-free closed loop and a small Monte Carlo through the command line, then the row's own
certificate and tube comparison."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from pipeline.report.robots import (
    certificate_store,
    certify_robot,
    certify_robots,
    robot_row,
    robots_markdown,
)

FAST_SYNTHESIS = ("bound.budget=5000", "bound.metric.conditions=[100]", "bound.refits=2",
                  "bound.metric.tol=1e-3")


@pytest.mark.slow
def test_a_robot_row_comes_from_its_runs_and_its_own_certificate(tmp_path):
    # make robots' order: the certificate (timed, once), then the closed loops reading it
    seconds = certify_robot("ledge", "cartpole_ledge", tmp_path, extra=FAST_SYNTHESIS)
    store = certificate_store(tmp_path, "ledge")
    certificates = sorted(store.glob("*.npz"))
    assert seconds > 0 and len(certificates) == 1
    for name, extra in (("ledge_nominal", ("sim.noise=false",)),
                        ("ledge_mpc", ("sim.n_trajectories=4", "sim.workers=1"))):
        subprocess.run([sys.executable, "-m", "pipeline.run", "scenario=cartpole_ledge",
                        *FAST_SYNTHESIS, f"bound.metric.cache={store}", *extra,
                        f"hydra.run.dir={tmp_path / name}"],
                       check=True, capture_output=True, text=True)
    row = robot_row("ledge", "cartpole_ledge", tmp_path, extra=FAST_SYNTHESIS)
    # the row read the certificate and its time: nothing was certified again
    assert row.seconds == seconds and sorted(store.glob("*.npz")) == certificates
    assert row.L_M < 1.0 and row.condition <= 100.0 + 1e-6
    assert "theta ∈ [-0.15, 0.15]" in row.region
    # the sound tube is above the Monte Carlo's quantile of the same error, in the same norm
    assert row.r_T > row.quantile > 0
    assert row.feasible and row.every_step and row.fallbacks == 0
    assert (row.safe, row.held, row.n) == (4, 4, 4)
    table = robots_markdown([row])
    assert "| ledge (`cartpole_ledge`) |" in table and "4 / 4 [" in table


@pytest.mark.slow
def test_certificates_made_two_at_a_time_are_the_ones_made_alone(tmp_path):
    """make robots certifies two robots at once, each in its own process: the same
    certificates (the same arrays; a store's path is part of its file names) as one at a
    time, each time kept with how many ran at a time (one robot: alone, whatever --jobs)."""
    robots = {"ledge": "cartpole_ledge", "cartpole": "cartpole_certified"}
    alone = certify_robots({"ledge": "cartpole_ledge"}, tmp_path / "alone", jobs=2,
                           extra=FAST_SYNTHESIS)
    together = certify_robots(robots, tmp_path / "together", jobs=2,
                              order={"cartpole": 9.0, "ledge": 1.0}, extra=FAST_SYNTHESIS)
    assert list(together) == ["cartpole", "ledge"] and min(together.values()) > 0
    files = [sorted(certificate_store(tmp_path / where, "ledge").glob("*.npz"))
             for where in ("alone", "together")]
    assert len(files[0]) == len(files[1]) >= 1
    for first, second in zip(*files, strict=True):
        with np.load(first) as a, np.load(second) as b:
            assert sorted(a.files) == sorted(b.files)
            for array in a.files:
                np.testing.assert_array_equal(a[array], b[array])
    timings = {where: json.loads((certificate_store(tmp_path / where, "ledge")
                                  / "certificate.json").read_text())
               for where in ("alone", "together")}
    assert timings["together"]["at_once"] == 2
    assert timings["together"]["seconds"] == together["ledge"]
    assert timings["alone"]["at_once"] == 1 and alone["ledge"] > 0


def test_a_stored_time_counts_only_for_the_certificate_it_timed(tmp_path):
    from pipeline.report.robots import _stored_seconds

    store = certificate_store(tmp_path, "ledge")
    store.mkdir()
    assert _stored_seconds(store, "cartpole_ledge", FAST_SYNTHESIS) is None
    (store / "certificate.json").write_text(json.dumps(
        {"scenario": "cartpole_ledge", "extra": list(FAST_SYNTHESIS), "seconds": 12.5}))
    assert _stored_seconds(store, "cartpole_ledge", FAST_SYNTHESIS) == (12.5, 1)
    # another scenario or other certificate settings: not this time
    assert _stored_seconds(store, "cartpole_certified", FAST_SYNTHESIS) is None
    assert _stored_seconds(store, "cartpole_ledge", ()) is None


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


def test_a_time_measured_beside_another_certificate_says_so():
    from dataclasses import replace
    from pathlib import Path

    from pipeline.report.robots import load_rows

    row = load_rows(Path(__file__).resolve().parents[1] / "results" / "robots.json")["bicycle"]
    alone, shared = (robots_markdown([replace(row, certified_at_once=k)]) for k in (1, 2))
    assert f"| {row.seconds:.0f} s |" in alone and "at a time)" not in alone.split("\n\n")[0]
    assert f"| {row.seconds:.0f} s (2 at a time) |" in shared


def test_only_refuses_without_the_kept_rows(tmp_path, capsys):
    from pipeline.report.robots import main

    with pytest.raises(SystemExit):
        main([str(tmp_path), "--out", str(tmp_path / "robots.md"), "--only", "cartpole"])
    assert "no kept row for" in capsys.readouterr().err
