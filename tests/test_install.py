"""A non-editable install finds its configs: the package runs from a fresh environment."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _package_list() -> list[str]:
    import tomllib

    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]


def test_the_package_list_holds_every_package_of_the_checkout() -> None:
    # pyproject.toml lists the packages (conf/ installs as pipeline.conf): a new subpackage
    # must be added there, or a non-editable install would miss it
    found = {".".join(p.parent.relative_to(REPO).parts)
             for p in (REPO / "pipeline").rglob("__init__.py")}
    found |= {"pipeline.conf", "hydra_plugins.erosion_mpc_slurm"}
    assert set(_package_list()) == found


@pytest.mark.slow
def test_a_non_editable_install_runs_outside_the_checkout(non_editable_install) -> None:
    env_dir, environment, work = non_editable_install
    python = env_dir / "bin" / "python"
    where = subprocess.run([python, "-c", "import pipeline; print(pipeline.__file__)"],
                           cwd=work, capture_output=True, text=True, check=True,
                           env=environment).stdout.strip()
    assert Path(where).is_relative_to(env_dir), where
    assert (Path(where).parent / "py.typed").is_file(), "the PEP 561 marker is not installed"
    for command in ([python, "-m", "pipeline.run"], [env_dir / "bin" / "erosion-mpc"]):
        out = f"out_{len(command)}"
        run = subprocess.run([*command, "delta=1e-2", "tubes.empirical_samples=2000",
                              f"hydra.run.dir={out}"],
                             cwd=work, capture_output=True, text=True, timeout=600,
                             env=environment)
        assert run.returncode == 0, run.stderr[-2000:]
        assert (work / out / "summary.parquet").is_file()
        assert (work / out / "tubes.png").is_file()
