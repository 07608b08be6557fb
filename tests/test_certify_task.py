"""``experiment=certify``: one table of a system's certified constants, each row above the
values sampled at points, or a one-line refusal."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.tasks.certification import certificate_markdown, certificate_table

REPO = Path(__file__).resolve().parent.parent


def test_the_table_holds_both_constants_with_their_regions(load_config):
    cfg = load_config("system=drag_hovercraft", "experiment=certify",
                      "bound.metric.conditions=[10]")
    table = certificate_table(cfg)
    euclidean, metric = table.iloc[0], table.iloc[1]
    assert euclidean["constant"] == "Euclidean L" and metric["constant"].startswith("L_M")
    for row in (euclidean, metric):
        assert row["certified"] >= row["sampled"] and row["gap"] == pytest.approx(
            row["certified"] - row["sampled"])
        assert row["sub_boxes"] >= 1 and "v_x ∈ [" in row["worst_sub_box"]
    assert metric["certified"] < 1.0 < euclidean["certified"]
    # the metric's region frees the positions the Jacobian ignores; the Euclidean one lists them
    assert "p_x" in euclidean["region"] and "p_x" not in metric["region"]
    text = certificate_markdown(table)
    assert text.count("\n") == 4 and "| Euclidean L | 1.00" in text


def test_a_system_the_certificate_refuses_gets_its_reason(load_config):
    table = certificate_table(load_config("system=unicycle_declared", "experiment=certify"))
    assert table["refused"].str.contains("floor may switch").all()
    assert "refused: " in certificate_markdown(table)


@pytest.mark.slow
def test_the_command_prints_and_writes_the_table(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-m", "pipeline.run",
                           "system=saturated_double_integrator", "experiment=certify",
                           f"hydra.run.dir={tmp_path}"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Euclidean L: 1.03846975" in done.stdout
    written = (tmp_path / "certificate.md").read_text()
    assert written.startswith("| constant | certified |") and np.isfinite(
        float(written.splitlines()[2].split("|")[2]))


@pytest.mark.slow
def test_a_grown_region_holds_the_path_and_its_certificate_is_below_the_target(
        load_config, monkeypatch):
    from pipeline.tasks import certification

    monkeypatch.setattr(certification, "GROWTH", (0.0, 0.5))
    cfg = load_config("system=drag_hovercraft", "experiment=certify", "+certify.grow=true")
    grown = certification.grow_region(cfg, 1.001, kappa=10.0)
    assert grown.low is not None and grown.high is not None and grown.margin == 0.5
    assert grown.certified is not None and grown.certified < 1.001
    x0, goal = np.asarray(cfg.system.x0), np.zeros(4)
    assert np.all(grown.low <= np.minimum(x0, goal)) and np.all(grown.high >= np.maximum(x0, goal))
    assert "system.lipschitz_region: {low: [" in certification.grown_line(cfg, grown, 1.001)
    # a target no metric reaches: none, said in one line
    none = certification.grow_region(cfg, 0.5, kappa=10.0)
    assert none.low is None and none.tried == ((0.0, pytest.approx(none.tried[0][1])),)
    assert certification.grown_line(cfg, none, 0.5).startswith("grown region: none below")


def test_bad_certify_settings_name_the_field(load_config):
    from pipeline.errors import ParameterError

    with pytest.raises(ParameterError) as info:
        load_config("system=drag_hovercraft", "experiment=certify", "+certify.grow=yes")
    assert info.value.field == "certify.grow"
    with pytest.raises(ParameterError) as info:
        load_config("system=drag_hovercraft", "experiment=certify", "+certify.target=0")
    assert info.value.field == "certify.target"
