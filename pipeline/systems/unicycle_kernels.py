"""Compiled (numba) per-step work of the unicycle: rollouts and linearisations.

The MPC rolls two states out over m steps and linearises both rollouts several times per
step; on 3-vectors numpy's per-call overhead was most of that time. These kernels are the
same scalar maths as :meth:`Unicycle.step`, :meth:`Unicycle.jac_x` and :meth:`Unicycle.jac_u`
(the numpy references), tested equal to them within 1e-12.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["linearise", "rollout"]

#: Below this distance from the goal the polar angle is undefined (as in the numpy model).
AT_GOAL = 1e-9
#: Below this |α| the Taylor series of sin(2α)/(2α) and its derivative are used.
SMALL_ALPHA = 1e-4


@numba.njit(cache=True)
def _wrap(angle: float) -> float:
    if -math.pi < angle <= math.pi:
        return angle
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@numba.njit(cache=True)
def rollout(x0: np.ndarray, u: np.ndarray, eta: float, gamma: float, k_gain: float, h: float,
            gx: float, gy: float) -> np.ndarray:
    """States under inputs ``u`` (m, 2) from each row of ``x0`` (B, 3): (m + 1, B, 3).

    The heading is kept continuous along the rollout (each step is taken in the chart of the
    previous state), as :meth:`System.rollout` does.
    """
    m, batch = u.shape[0], x0.shape[0]
    out = np.empty((m + 1, batch, 3))
    for b in range(batch):
        px, py, theta = x0[b, 0], x0[b, 1], x0[b, 2]
        out[0, b, 0], out[0, b, 1], out[0, b, 2] = px, py, theta
        for k in range(m):
            dx, dy = px - gx, py - gy
            e = math.hypot(dx, dy)
            phi = 0.0 if e < AT_GOAL else math.atan2(-dy, -dx)
            alpha = _wrap(phi - theta)
            c = math.sin(2.0 * alpha) / (2.0 * alpha) if alpha != 0.0 else 1.0
            speed = gamma * math.cos(alpha) * e + u[k, 0]
            omega = k_gain * alpha + gamma * c * (alpha + h * phi)
            px, py = px + eta * speed * math.cos(theta), py + eta * speed * math.sin(theta)
            theta = theta + _wrap(eta * (omega + u[k, 1]))
            out[k + 1, b, 0], out[k + 1, b, 1], out[k + 1, b, 2] = px, py, theta
    return out


@numba.njit(cache=True)
def linearise(rollouts: np.ndarray, u: np.ndarray, eta: float, gamma: float, k_gain: float,
              h: float, gx: float, gy: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A, B, c`` of ``x_{k+1} ≈ A_k x_k + B_k u_k + c_k`` about each rollout.

    ``rollouts`` is (m + 1, B, 3) and ``u`` (m, 2); returns A (m, B, 3, 3), B (m, B, 3, 2)
    and c (m, B, 3), with ``c = x_{k+1} - A x_k - B u_k`` along the rollout.
    """
    m, batch = u.shape[0], rollouts.shape[1]
    A = np.zeros((m, batch, 3, 3))
    B = np.zeros((m, batch, 3, 2))
    c = np.empty((m, batch, 3))
    for k in range(m):
        for b in range(batch):
            px, py, theta = rollouts[k, b, 0], rollouts[k, b, 1], rollouts[k, b, 2]
            dx, dy = px - gx, py - gy
            e = math.hypot(dx, dy)
            at_goal = e < AT_GOAL
            phi = 0.0 if at_goal else math.atan2(-dy, -dx)
            alpha = _wrap(phi - theta)
            if abs(alpha) < SMALL_ALPHA:
                sc = 1.0 - 2.0 * alpha**2 / 3.0
                dsc = -4.0 * alpha / 3.0 + 8.0 * alpha**3 / 15.0
            else:
                sc = math.sin(2 * alpha) / (2 * alpha)
                dsc = (2 * alpha * math.cos(2 * alpha) - math.sin(2 * alpha)) / (2 * alpha**2)
            if at_goal:  # e is not differentiable at the goal: zero gradients
                ge0 = ge1 = gp0 = gp1 = 0.0
            else:
                ge0, ge1 = dx / e, dy / e
                gp0, gp1 = -dy / e**2, dx / e**2
            # gradients w.r.t. (p_x, p_y, θ): grad_alpha = grad_phi - (0, 0, 1)
            ga0, ga1, ga2 = gp0, gp1, -1.0
            cos_a, sin_a = math.cos(alpha), math.sin(alpha)
            gv0 = gamma * (cos_a * ge0 - (e * sin_a) * ga0)
            gv1 = gamma * (cos_a * ge1 - (e * sin_a) * ga1)
            gv2 = gamma * (cos_a * 0.0 - (e * sin_a) * ga2)
            w = k_gain + gamma * dsc * (alpha + h * phi) + gamma * sc
            wh = gamma * sc * h
            go0, go1, go2 = w * ga0 + wh * gp0, w * ga1 + wh * gp1, w * ga2 + wh * 0.0
            speed = gamma * cos_a * e + u[k, 0]
            cos_t, sin_t = math.cos(theta), math.sin(theta)
            A[k, b, 0, 0] = 1.0 + eta * (cos_t * gv0)
            A[k, b, 0, 1] = eta * (cos_t * gv1)
            A[k, b, 0, 2] = eta * (cos_t * gv2 - speed * sin_t)
            A[k, b, 1, 0] = eta * (sin_t * gv0)
            A[k, b, 1, 1] = 1.0 + eta * (sin_t * gv1)
            A[k, b, 1, 2] = eta * (sin_t * gv2 + speed * cos_t)
            A[k, b, 2, 0] = eta * go0
            A[k, b, 2, 1] = eta * go1
            A[k, b, 2, 2] = 1.0 + eta * go2
            B[k, b, 0, 0] = eta * cos_t
            B[k, b, 1, 0] = eta * sin_t
            B[k, b, 2, 1] = eta
            for i in range(3):
                value = rollouts[k + 1, b, i]
                for j in range(3):
                    value -= A[k, b, i, j] * rollouts[k, b, j]
                for j in range(2):
                    value -= B[k, b, i, j] * u[k, j]
                c[k, b, i] = value
    return A, B, c
