"""Shared helpers for the tests."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from pipeline.compose import compose_raw, load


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
