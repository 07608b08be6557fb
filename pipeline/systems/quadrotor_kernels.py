"""Compiled (numba) per-step work of the planar quadrotor: rollouts and linearisations.

The MPC rolls the measured and the nominal state out over m steps and linearises both
rollouts every step; as a Python loop that was a fifth of a real-time step. These kernels are
the same scalar maths as :meth:`PlanarQuadrotor.step`, :meth:`PlanarQuadrotor.jac_x` and
:meth:`PlanarQuadrotor.jac_u` (the numpy references), tested equal to them within 1e-12.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["linearise", "rollout"]


@numba.njit(cache=True)
def rollout(x0: np.ndarray, u: np.ndarray, gain: np.ndarray, goal: np.ndarray, eta: float,
            g: float, mass: float, spin: float) -> np.ndarray:
    """States under inputs ``u`` (m, 2) from each row of ``x0`` (B, 6): (m + 1, B, 6).

    ``gain`` is the LQR gain K (2, 6) of the stabiliser ``-K (x - goal)``; ``spin`` is
    arm / inertia.
    """
    m, batch = u.shape[0], x0.shape[0]
    out = np.empty((m + 1, batch, 6))
    for b in range(batch):
        px, pz, th, vx, vz, om = x0[b, 0], x0[b, 1], x0[b, 2], x0[b, 3], x0[b, 4], x0[b, 5]
        out[0, b, :] = x0[b]
        for k in range(m):
            thrust = u[k, 0]
            torque = u[k, 1]
            for j, value in enumerate((px, pz, th, vx, vz, om)):
                thrust -= gain[0, j] * (value - goal[j])
                torque -= gain[1, j] * (value - goal[j])
            c, s = math.cos(th), math.sin(th)
            px, pz, th, vx, vz, om = (
                px + eta * (vx * c - vz * s),
                pz + eta * (vx * s + vz * c),
                th + eta * om,
                vx + eta * (vz * om - g * s),
                vz + eta * (-vx * om - g * c + g + thrust / mass),
                om + eta * spin * torque,
            )
            out[k + 1, b, 0], out[k + 1, b, 1], out[k + 1, b, 2] = px, pz, th
            out[k + 1, b, 3], out[k + 1, b, 4], out[k + 1, b, 5] = vx, vz, om
    return out


@numba.njit(cache=True)
def linearise(rollouts: np.ndarray, u: np.ndarray, gain: np.ndarray, input_matrix: np.ndarray,
              eta: float, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A, B, c`` of ``x_{k+1} ≈ A_k x_k + B_k u_k + c_k`` about each rollout.

    ``rollouts`` is (m + 1, B, 6) and ``u`` (m, 2); ``input_matrix`` is the constant B (6, 2)
    through which the stabiliser's feedback ``-K (x - goal)`` also enters. Returns
    A (m, B, 6, 6), B (m, B, 6, 2) and c (m, B, 6), ``c = x_{k+1} - A x_k - B u_k``.
    """
    m, batch = u.shape[0], rollouts.shape[1]
    feedback = input_matrix @ gain  # (6, 6)
    A = np.empty((m, batch, 6, 6))
    B = np.empty((m, batch, 6, 2))
    c = np.empty((m, batch, 6))
    for k in range(m):
        for b in range(batch):
            th, vx, vz, om = rollouts[k, b, 2], rollouts[k, b, 3], rollouts[k, b, 4], \
                rollouts[k, b, 5]
            cs, sn = math.cos(th), math.sin(th)
            for i in range(6):
                for j in range(6):
                    A[k, b, i, j] = (1.0 if i == j else 0.0) - feedback[i, j]
            A[k, b, 0, 2] += eta * (-vx * sn - vz * cs)
            A[k, b, 0, 3] += eta * cs
            A[k, b, 0, 4] += eta * -sn
            A[k, b, 1, 2] += eta * (vx * cs - vz * sn)
            A[k, b, 1, 3] += eta * sn
            A[k, b, 1, 4] += eta * cs
            A[k, b, 2, 5] += eta
            A[k, b, 3, 2] += eta * (-g * cs)
            A[k, b, 3, 4] += eta * om
            A[k, b, 3, 5] += eta * vz
            A[k, b, 4, 2] += eta * g * sn
            A[k, b, 4, 3] += eta * -om
            A[k, b, 4, 5] += eta * -vx
            B[k, b] = input_matrix
            for i in range(6):
                value = rollouts[k + 1, b, i]
                for j in range(6):
                    value -= A[k, b, i, j] * rollouts[k, b, j]
                for j in range(2):
                    value -= input_matrix[i, j] * u[k, j]
                c[k, b, i] = value
    return A, B, c
