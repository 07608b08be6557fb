"""Linear system ``x+ = A x + B u``: its error dynamics are exactly ``e+ = A e + w``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.errors import ParameterError, check_range
from pipeline.systems.base import System

__all__ = ["Linear"]


class Linear(System):
    """``x+ = A x + B u`` with the input box ``‖u‖∞ <= u_max``.

    Parameters
    ----------
    A : (n, n) array-like
    B : (n, p) array-like
    u_max : float
    """

    name = "linear"

    def __init__(self, A: Sequence[Sequence[float]], B: Sequence[Sequence[float]],
                 u_max: float = 1.0) -> None:
        a = np.asarray(A, dtype=float)
        b = np.asarray(B, dtype=float)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1 or not np.all(np.isfinite(a)):
            raise ParameterError("system.A", np.asarray(A).tolist(), "a finite square matrix")
        if b.ndim != 2 or b.shape[0] != a.shape[0] or not np.all(np.isfinite(b)):
            raise ParameterError("system.B", np.asarray(B).tolist(),
                                 f"a finite matrix with {a.shape[0]} rows")
        u_max = check_range("system.u_max", u_max, low=0.0, low_open=True)
        self.A, self.B = a, b
        self.state_names = tuple(f"x{i}" for i in range(a.shape[0]))
        self.input_names = tuple(f"u{i}" for i in range(b.shape[1]))
        self.u_low = np.full(b.shape[1], -u_max)
        self.u_high = np.full(b.shape[1], u_max)
        # For a linear map the Euclidean Lipschitz constant is exact: ‖A‖₂.
        self.paper_lipschitz = None

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        result: np.ndarray = x @ self.A.T + u @ self.B.T
        return result

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        return np.broadcast_to(self.A, (*x.shape[:-1], *self.A.shape)).copy()

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        return np.broadcast_to(self.B, (*x.shape[:-1], *self.B.shape)).copy()
