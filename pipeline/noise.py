"""Noise models that know their sub-Gaussian parameter σ (THEORY section 1)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from pipeline.errors import ParameterError, check_range

__all__ = ["GaussianNoise", "NoiseModel", "UniformNoise", "build"]


class NoiseModel(ABC):
    """Zero-mean i.i.d. noise ``w_t`` in R^n with a known sub-Gaussian parameter."""

    kind: str
    n: int

    @property
    @abstractmethod
    def sigma(self) -> float:
        """σ with ``E exp(λ<l, w>) <= exp(λ²σ²/2)`` for every unit vector l (σ, not σ²)."""

    @abstractmethod
    def sample(self, rng: np.random.Generator, size: int | tuple[int, ...]) -> np.ndarray:
        """Draw noise of shape ``(*size, n)``."""

    @abstractmethod
    def describe(self) -> str:
        """One-line description for logs and tables."""


class GaussianNoise(NoiseModel):
    """``N(0, Σ)`` with ``Σ = variance · I`` or a full covariance; ``σ² = λ_max(Σ)`` exactly."""

    kind = "gaussian"

    def __init__(self, n: int, variance: float | Sequence[Sequence[float]]) -> None:
        self.n = check_range("n", n, low=1, integer=True)
        if np.ndim(variance) == 0:
            v = check_range("noise.variance", variance, low=0.0, low_open=True)
            self.cov = v * np.eye(self.n)
        else:
            cov = np.asarray(variance, dtype=float)
            if cov.shape != (self.n, self.n) or not np.allclose(cov, cov.T):
                raise ParameterError("noise.variance", cov.tolist(),
                                     f"a positive number or a symmetric {self.n}x{self.n} matrix")
            if np.linalg.eigvalsh(cov).min() <= 0:
                raise ParameterError("noise.variance", cov.tolist(), "a positive definite matrix")
            self.cov = cov
        self._chol = np.linalg.cholesky(self.cov)

    @property
    def sigma(self) -> float:
        """sqrt of the largest eigenvalue of the covariance (a Gaussian is σ-sub-Gaussian)."""
        return float(np.sqrt(np.linalg.eigvalsh(self.cov).max()))

    def sample(self, rng: np.random.Generator, size: int | tuple[int, ...]) -> np.ndarray:
        size = (size,) if isinstance(size, int) else tuple(size)
        return rng.standard_normal((*size, self.n)) @ self._chol.T

    def describe(self) -> str:
        if np.allclose(self.cov, self.cov[0, 0] * np.eye(self.n)):
            return f"gaussian(σ²={self.sigma**2:.4g})"
        return f"gaussian(Σ, λ_max = σ² = {self.sigma**2:.4g})"


class UniformNoise(NoiseModel):
    """Independent ``U[-a_i, a_i]`` per coordinate; Hoeffding gives ``σ = max_i a_i``."""

    kind = "uniform"

    def __init__(self, n: int, half_width: float | Sequence[float]) -> None:
        self.n = check_range("n", n, low=1, integer=True)
        a = np.broadcast_to(np.asarray(half_width, dtype=float), (self.n,)).copy()
        if np.any(~np.isfinite(a)) or np.any(a <= 0):
            raise ParameterError("noise.half_width", np.asarray(half_width).tolist(),
                                 "positive numbers (one, or one per state)")
        self.half_width = a

    @property
    def sigma(self) -> float:
        """The largest half-width a (by Hoeffding, U[-a, a] is a-sub-Gaussian)."""
        return float(self.half_width.max())

    def sample(self, rng: np.random.Generator, size: int | tuple[int, ...]) -> np.ndarray:
        size = (size,) if isinstance(size, int) else tuple(size)
        result: np.ndarray = rng.uniform(-1.0, 1.0, (*size, self.n)) * self.half_width
        return result

    def describe(self) -> str:
        return f"uniform(a={self.sigma:.4g})"


def build(kind: str, n: int, *, variance: float | Sequence[Sequence[float]] | None = None,
          half_width: float | None = None) -> NoiseModel:
    """Build a noise model by kind (``gaussian`` needs ``variance``, a number or a covariance
    matrix; ``uniform`` needs ``half_width``)."""
    if kind == "gaussian":
        if variance is None:
            raise ParameterError("noise.variance", None, "a positive number for gaussian noise")
        return GaussianNoise(n, variance)
    if kind == "uniform":
        if half_width is None:
            raise ParameterError("noise.half_width", None, "a positive number for uniform noise")
        return UniformNoise(n, half_width)
    raise ParameterError("noise.kind", kind, "one of gaussian, uniform")
