"""Config composition and validation, the CLI's one-line errors, and an end-to-end run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from pipeline import assemble, config
from pipeline.compose import compose_raw
from pipeline.errors import ParameterError
from pipeline.sinks.parquet import SUMMARY_SCHEMA, TUBE_SCHEMA, WIDTH_SCHEMA
from pipeline.tasks.tube_comparison import compare

REPO = Path(__file__).resolve().parent.parent


def composed(*overrides: str) -> dict:
    return compose_raw(*overrides)


@pytest.mark.parametrize("system", ["unicycle", "quadrotor", "linear"])
@pytest.mark.parametrize("noise", ["gaussian", "uniform"])
def test_every_shipped_config_validates(system, noise):
    cfg = config.parse(composed(f"system={system}", f"noise={noise}"))
    assert cfg.system.name == system and cfg.T == cfg.system.T
    built = assemble.build_system(cfg.system)
    model, source = assemble.build_noise(cfg.noise, cfg.system, built.n)
    assert model.sigma > 0 and "paper" in source


def test_noise_readings_and_overrides():
    eta2 = config.parse(composed())
    literal = config.parse(composed("noise.reading=literal"))
    given = config.parse(composed("noise.variance=1e-2"))
    sigma = {name: assemble.build_noise(c.noise, c.system, 3)[0].sigma
             for name, c in (("eta2", eta2), ("literal", literal), ("given", given))}
    assert sigma["eta2"] ** 2 == pytest.approx(2e-4)
    assert sigma["literal"] ** 2 == pytest.approx(2e-3)
    assert sigma["given"] ** 2 == pytest.approx(1e-2)


@pytest.mark.parametrize(
    ("override", "field", "allowed"),
    [
        ("delta=0", "delta", "(0, 1)"),
        ("delta=1", "delta", "(0, 1)"),
        ("delta=1.5", "delta", "(0, 1)"),
        ("delta=-1e-3", "delta", "(0, 1)"),
        ("delta=abc", "delta", "(0, 1)"),
        ("noise.variance=0", "noise.variance", "(0, inf)"),
        ("noise.variance=-2e-4", "noise.variance", "(0, inf)"),
        ("T=0", "T", "[1, inf)"),
        ("lipschitz=-0.5", "lipschitz", "[0, inf)"),
        ("lipschitz=guess", "lipschitz", "'paper', 'estimated'"),
        ("bound.dt=0", "bound.dt", "[1, 30]"),
        ("bound.dt=31", "bound.dt", "[1, 30]"),
        ("bound.eps=0", "bound.eps", "(0, 1)"),
        ("bound.eps=1.5", "bound.eps", "(0, 1)"),
        ("system.params.gamma=-1", "system.params.gamma", "(0, inf)"),
        ("system.x0=[1,2]", "system.x0", "3 finite numbers"),
        ("tubes.compare=[liu,nope]", "tubes.compare", "one of"),
        ("seed=-1", "seed", "[0, inf)"),
    ],
)
def test_parse_rejects_bad_values(override, field, allowed):
    with pytest.raises(ParameterError) as info:
        config.parse(composed(override))
    assert info.value.field == field
    assert allowed in str(info.value)


def test_n_below_one_is_rejected():
    with pytest.raises(ParameterError) as info:
        config.parse(composed("system=linear", "system.params.A=[]", "system.params.B=[]"))
    assert info.value.field == "system.params.A"


def run_cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "pipeline.run", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("delta=1.5", "delta = 1.5"),
        ("noise.variance=-1", "noise.variance = -1"),
        ("T=0", "T = 0"),
        ("lipschitz=-0.5", "lipschitz = -0.5"),
        ("bound.dt=0", "bound.dt = 0"),
        ("bound.eps=1.5", "bound.eps = 1.5"),
        ("system=foo", "system = 'foo'"),
        ("bound=liu,foo", "bound = 'foo'"),
        ("system.params.A=[]", "system.params.A"),
    ],
)
@pytest.mark.slow
def test_cli_bad_input_is_one_line_and_no_traceback(override, expected, tmp_path):
    args = [override, f"hydra.run.dir={tmp_path}"]
    if override.startswith("system.params.A"):
        args = ["system=linear", override, "system.params.B=[]", f"hydra.run.dir={tmp_path}"]
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and expected in lines[0]
    assert "allowed" in lines[0] and "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "tubes.parquet").exists()


@pytest.mark.slow
def test_run_writes_tables_and_figure_and_is_reproducible(tmp_path):
    outputs = []
    for attempt in ("a", "b"):
        out = tmp_path / attempt
        result = run_cli("system=linear", "tubes.empirical_samples=2000", "delta=0.01",
                         "noise=uniform", f"hydra.run.dir={out}")
        assert result.returncode == 0, result.stderr
        assert f"wrote {out / 'tubes.parquet'}" in result.stdout
        outputs.append(out)
    for out in outputs:
        assert pq.read_schema(out / "tubes.parquet").remove_metadata() == TUBE_SCHEMA
        assert pq.read_schema(out / "widths.parquet").remove_metadata() == WIDTH_SCHEMA
        assert pq.read_schema(out / "summary.parquet").remove_metadata() == SUMMARY_SCHEMA
        assert (out / "tubes.png").stat().st_size > 20_000
    curves = pd.read_parquet(outputs[0] / "tubes.parquet")
    assert len(curves) == 4 * 51  # four bounds, T = 50
    assert set(curves["bound"]) == {"liu", "kohler", "kohler_union", "empirical"}
    assert (curves.groupby("bound")["radius"].first() == 0).all()
    assert curves["lipschitz_source"].iloc[0].startswith("exact")
    assert curves["noise"].iloc[0].startswith("uniform")
    widths = pd.read_parquet(outputs[0] / "widths.parquet")
    assert widths["delta"].min() == pytest.approx(1e-8)
    assert widths[widths.bound == "empirical"]["delta"].min() >= 1 / 2000
    summary = pd.read_parquet(outputs[0] / "summary.parquet").set_index("bound")
    # linear system: L = ‖A‖₂ is exact, so every analytic bound must cover the rollouts
    assert (summary["coverage_verdict"] == "consistent").all()
    assert summary.loc["liu", "coverage_all_t"] >= 0.99
    for name in ("summary.parquet", "tubes.parquet", "widths.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(outputs[0] / name),
                                      pd.read_parquet(outputs[1] / name))


@pytest.mark.slow
def test_paper_lipschitz_constant_is_unsound_for_the_quadrotor():
    """THEORY section 6, checked: with L = 0.9985 the Liu tube misses most stabiliser-only
    rollouts of our quadrotor; the coverage check says so instead of hiding it."""
    cfg = config.parse(composed("system=quadrotor", "tubes.empirical_samples=1000",
                                "tubes.compare=[liu,kohler]", "delta=0.01", "T=1000"))
    summary = compare(cfg).summary.set_index("bound")
    assert summary.loc["liu", "coverage_verdict"] == "violated"
    assert summary.loc["liu", "coverage_ci_high"] < 0.9
    assert summary.loc["kohler", "coverage_verdict"] == "consistent"


@pytest.mark.slow
def test_cli_mpc_run_writes_tables_and_recording(tmp_path):
    result = run_cli("scenario=unicycle_gap", "bound=liu", "delta=1e-3", "T=10",
                     "mpc.horizon=10", f"hydra.run.dir={tmp_path}")
    assert result.returncode == 0, result.stderr
    for name in ("runs.parquet", "steps.parquet", "recording.rrd"):
        assert (tmp_path / name).stat().st_size > 0
        assert f"wrote {tmp_path / name}" in result.stdout
    assert f"view it: rerun {tmp_path / 'recording.rrd'}" in result.stdout
    assert "feasible (Thm 1: a verified plan at t = 0)" in result.stdout
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    assert len(runs) == 1 and runs["bound"].iloc[0] == "liu" and runs["T"].iloc[0] == 10
