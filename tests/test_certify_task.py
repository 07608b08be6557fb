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
    from pipeline import region

    monkeypatch.setattr(region, "GROWTH", (0.0, 0.5))
    cfg = load_config("system=drag_hovercraft", "experiment=certify", "+certify.grow=true")
    system = cfg.system.build()
    grown = region.grow_region(system, cfg.system.x0, cfg.T, 1.001, kappa=10.0)
    assert grown.low is not None and grown.high is not None and grown.margin == 0.5
    assert grown.certified is not None and grown.certified < 1.001
    x0, goal = np.asarray(cfg.system.x0), np.zeros(4)
    assert np.all(grown.low <= np.minimum(x0, goal)) and np.all(grown.high >= np.maximum(x0, goal))
    assert "system.lipschitz_region: {low: [" in region.grown_line(grown, 1.001)
    # a target no metric reaches: none, said in one line
    none = region.grow_region(system, cfg.system.x0, cfg.T, 0.5, kappa=10.0)
    assert none.low is None and none.tried == ((0.0, pytest.approx(none.tried[0][1])),)
    assert region.grown_line(none, 0.5).startswith("grown region: none below")


def test_bad_certify_settings_name_the_field(load_config):
    from pipeline.errors import ParameterError

    with pytest.raises(ParameterError) as info:
        load_config("system=drag_hovercraft", "experiment=certify", "+certify.grow=yes")
    assert info.value.field == "certify.grow"
    with pytest.raises(ParameterError) as info:
        load_config("system=drag_hovercraft", "experiment=certify", "+certify.target=0")
    assert info.value.field == "certify.target"


def test_an_auto_region_needs_the_certified_metric_bound_and_a_positive_target(
        load_config, compose_config):
    from pipeline import config
    from pipeline.errors import ParameterError

    with pytest.raises(ParameterError, match=r"^system\.lipschitz_region = 'auto'.*"
                                             r"bound=liu_certified.*this run's bound is liu"):
        load_config("system=drag_hovercraft", "bound=liu", "system.lipschitz_region=auto")
    raw = compose_config("system=drag_hovercraft", "bound=liu_certified")
    for target, field in ((0, "system.lipschitz_region.auto"),
                          ({"auto": 1.001, "low": [0, 0, 0, 0]}, "system.lipschitz_region")):
        raw["system"]["lipschitz_region"] = target if isinstance(target, dict) else {
            "auto": target}
        with pytest.raises(ParameterError) as info:
            config.parse(raw)
        assert info.value.field == field


@pytest.mark.slow
def test_an_auto_region_is_grown_once_and_run_on(load_config, monkeypatch, capsys):
    from pipeline import config, region

    monkeypatch.setattr(region, "GROWTH", (0.0, 0.5))
    monkeypatch.setattr(config, "_GROWN", {})
    overrides = ("system=drag_hovercraft", "bound=liu_certified",
                 "system.lipschitz_region=auto")
    cfg = load_config(*overrides)
    low, high = np.asarray(cfg.system.lipschitz_low), np.asarray(cfg.system.lipschitz_high)
    x0, goal = np.asarray(cfg.system.x0), np.zeros(4)
    assert np.all(low <= np.minimum(x0, goal)) and np.all(high >= np.maximum(x0, goal))
    assert "grown region (L_M target 1.001)" in capsys.readouterr().err
    # parsed again in the same process: the same box, not grown again
    assert load_config(*overrides).system.lipschitz_low == cfg.system.lipschitz_low
    assert "grown region" in capsys.readouterr().err and len(config._GROWN) == 1
