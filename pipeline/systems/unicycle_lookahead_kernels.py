"""Compiled (numba) rollout of the look-ahead unicycle.

The MPC rolls both predictions out a few times per step; :meth:`System.rollout` takes each
of those steps through :meth:`UnicycleLookahead.step`'s numpy maths on 3-vectors, whose
per-call overhead was half of a look-ahead Monte Carlo's time (measured). :func:`rollout` is
the same scalar maths, exact and saturated steps alike, tested equal to the generic rollout
within 1e-12.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["rollout"]


@numba.njit(cache=True)
def _wrap(angle: float) -> float:
    # as pipeline.systems.base.wrap_angle: into (-π, π], odd multiples of π to +π
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@numba.njit(cache=True)
def rollout(x0: np.ndarray, u: np.ndarray, eta: float, gain: float, lookahead: float,
            max_turn: float, gx: float, gy: float) -> np.ndarray:
    """States under inputs ``u`` (m, 2) from each row of ``x0`` (B, 3): (m + 1, B, 3).

    Each step is :meth:`UnicycleLookahead.step` taken in the chart of the previous state
    (the heading kept continuous), as :meth:`System.rollout` does.
    """
    m, batch = u.shape[0], x0.shape[0]
    limit = math.sin(max_turn)
    out = np.empty((m + 1, batch, 3))
    for b in range(batch):
        qx, qy, theta = x0[b, 0], x0[b, 1], x0[b, 2]
        out[0, b, 0], out[0, b, 1], out[0, b, 2] = qx, qy, theta
        for k in range(m):
            ax = u[k, 0] - gain * (qx - gx)
            ay = u[k, 1] - gain * (qy - gy)
            c, s = math.cos(theta), math.sin(theta)
            wanted = eta * (-s * ax + c * ay) / lookahead
            sin_turn = min(max(wanted, -limit), limit)
            if abs(wanted) <= limit:  # exact: q + η a
                nx, ny = qx + eta * ax, qy + eta * ay
            else:  # saturated: where the body actually goes
                along = eta * (c * ax + s * ay)
                nx = qx + along * c + lookahead * sin_turn * -s
                ny = qy + along * s + lookahead * sin_turn * c
            heading = _wrap(theta + math.asin(sin_turn))
            qx, qy = qx + (nx - qx), qy + (ny - qy)
            theta = theta + _wrap(heading - theta)
            out[k + 1, b, 0], out[k + 1, b, 1], out[k + 1, b, 2] = qx, qy, theta
    return out
