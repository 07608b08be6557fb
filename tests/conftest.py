"""Shared helpers for the tests."""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import venv
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from pipeline.compose import compose_raw, load


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The tests marked slow first, the rest in their order: on two xdist workers the long
    ones then start at once and the short ones fill the gaps (longest first), instead of one
    worker finishing a long test alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def significantly_above(failures: int, trials: int, rate: float, alpha: float = 1e-4) -> bool:
    """One-sided binomial test: is ``failures / trials`` significantly above ``rate``?

    True when P(K >= failures | K ~ Bin(trials, rate)) < alpha, i.e. the data reject
    "the true failure probability is at most ``rate``" at level alpha.
    """
    return bool(binom.sf(failures - 1, trials, rate) < alpha)


def nonnormal_matrix(n: int, L: float, seed: int) -> np.ndarray:
    """A non-normal matrix with ‖A‖₂ = L: L · Q · diag(1, 0.9, 0.8, ...) with Q orthogonal."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return L * q @ np.diag(np.linspace(1.0, 0.5, n))


def orthogonal_matrix(n: int, L: float, seed: int) -> np.ndarray:
    """L times an orthogonal matrix: ‖A^t e‖ = L^t ‖e‖, the case where the bounds are tightest."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return L * q


@pytest.fixture
def load_config():
    """The composition helper: ``load_config(*overrides) -> RunConfig`` (packaged configs)."""
    return load


@pytest.fixture
def compose_config():
    """``compose_config(*overrides) -> dict``: the resolved config as plain data."""
    return compose_raw


REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def non_editable_install(tmp_path_factory):
    """erosion-mpc installed from the tracked files into a fresh venv (no editable link).

    Returns ``(env_dir, environment, work)``: the venv, the environment to run it in (its
    ``bin`` first on PATH, no PYTHONPATH) and an empty working directory outside the checkout.
    The dependencies come from this test's environment, as a plain path: its .pth files
    (among them the editable install of the checkout) are not run there.
    """
    root = tmp_path_factory.mktemp("install")
    source = root / "source"
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split("\0")
    for name in filter(None, files):
        if (REPO / name).is_file():
            target = source / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target)
    env_dir = root / "env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--no-deps", str(source)],
                   check=True, timeout=600)
    site = Path(sysconfig.get_paths()["purelib"])
    fresh_site = Path(subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True).stdout.strip())
    (fresh_site / "zz_dependencies.pth").write_text(f"{site}\n")
    work = root / "elsewhere"
    work.mkdir()
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    environment["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{environment.get('PATH', '')}"
    return env_dir, environment, work
