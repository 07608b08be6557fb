"""A non-editable install finds its configs: the package runs from a fresh environment."""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_a_non_editable_install_runs_outside_the_checkout(tmp_path: Path) -> None:
    # the tracked files only, copied out: the build sees what a clone would, and writes
    # nothing into the checkout
    source = tmp_path / "source"
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split("\0")
    for name in filter(None, files):
        target = source / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)
    env_dir = tmp_path / "env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--no-deps", str(source)],
                   check=True, timeout=600)
    # the dependencies come from this test's environment, as a plain path: its .pth files
    # (among them the editable install of the checkout) are not run there
    site = Path(sysconfig.get_paths()["purelib"])
    fresh_site = Path(subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True).stdout.strip())
    (fresh_site / "zz_dependencies.pth").write_text(f"{site}\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([python, "-c", "import pipeline; print(pipeline.__file__)"],
                           cwd=work, capture_output=True, text=True, check=True,
                           env=environment).stdout.strip()
    assert Path(where).is_relative_to(env_dir), where
    run = subprocess.run([python, "-m", "pipeline.run", "delta=1e-2",
                          "tubes.empirical_samples=2000", "hydra.run.dir=out"],
                         cwd=work, capture_output=True, text=True, timeout=600,
                         env=environment)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (work / "out" / "summary.parquet").is_file()
    assert (work / "out" / "tubes.png").is_file()
