"""Condensing: the linearised predictions as affine maps of the inputs (a numba kernel).

Along a linearisation ``x_{k+1} = A_k x_k + B_k u_k + c_k`` every predicted state is affine
in the stacked inputs ``u = (u_0, ..., u_{m-1})``: ``x_k = G_k u + d_k``. A dense QP solver
works on ``u`` alone, so the dynamics equalities of the sparse program disappear.
:func:`predictions` is the compiled kernel, :func:`predictions_reference` the same
recursion in numpy (tested equal within 1e-12).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["predictions", "predictions_reference"]


@numba.njit(cache=True)
def predictions(A: np.ndarray, B: np.ndarray, c: np.ndarray,
                x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``G`` (m + 1, n, m p) and ``d`` (m + 1, n) with ``x_k = G_k u + d_k``.

    ``A`` (m, n, n), ``B`` (m, n, p), ``c`` (m, n) and ``x0`` (n,). ``G_k`` has non-zeros
    only in its first ``k p`` columns (x_k depends on u_0..u_{k-1}), which the loops use.
    """
    m, n, p = B.shape
    G = np.zeros((m + 1, n, m * p))
    d = np.empty((m + 1, n))
    d[0] = x0
    for k in range(m):
        for i in range(n):
            for col in range(k * p):
                value = 0.0
                for j in range(n):
                    value += A[k, i, j] * G[k, j, col]
                G[k + 1, i, col] = value
            for q in range(p):
                G[k + 1, i, k * p + q] = B[k, i, q]
            value = c[k, i]
            for j in range(n):
                value += A[k, i, j] * d[k, j]
            d[k + 1, i] = value
    return G, d


def predictions_reference(A: np.ndarray, B: np.ndarray, c: np.ndarray,
                          x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`predictions` in plain numpy (the reference the kernel is tested against)."""
    m, n, p = B.shape
    G = np.zeros((m + 1, n, m * p))
    d = np.empty((m + 1, n))
    d[0] = x0
    for k in range(m):
        G[k + 1] = A[k] @ G[k]
        G[k + 1, :, k * p:(k + 1) * p] = B[k]
        d[k + 1] = A[k] @ d[k] + c[k]
    return G, d
