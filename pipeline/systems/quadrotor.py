"""Planar quadrotor with hover feed-forward and an LQR stabiliser about the goal."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_discrete_are

from pipeline.errors import ParameterError, check_range
from pipeline.systems import quadrotor_kernels
from pipeline.systems.base import System

__all__ = ["PlanarQuadrotor"]


class PlanarQuadrotor(System):
    """The paper's 6-state planar quadrotor, Euler-discretised with step η.

    State ``(p_x, p_z, θ, v_x, v_z, θ̇)`` with body-frame velocities; inputs ``(u1, u2)`` are
    added to the stabiliser's thrust and torque:
    ``thrust = m_q g + K_1 (x - goal) + u1``, ``torque = K_2 (x - goal) + u2``.
    The paper's stabiliser (from GVI-MP) is not given; THEORY section 5 prescribes hover
    feed-forward plus a discrete LQR gain about hover, with ``(Q, R)`` from the config.

    Parameters
    ----------
    eta, g, arm, inertia, mass : float
        Step η (paper 0.001), gravity, arm length l, moment of inertia J, mass m_q.
    u_max : float
        Input box ``‖u‖∞ <= u_max`` (paper: 3).
    lqr_q, lqr_r : sequence of float
        Diagonals of the LQR weights (6 and 2 entries, all > 0).
    goal : sequence of 6 floats
        Hover state the stabiliser regulates to.
    paper_lipschitz : float
        The paper's stated L ≈ 0.9985, kept for ``lipschitz: paper``.
    """

    name = "quadrotor"
    state_names = ("p_x", "p_z", "theta", "v_x", "v_z", "theta_dot")
    input_names = ("u_thrust", "u_torque")

    def __init__(
        self,
        eta: float = 0.001,
        g: float = 9.8,
        arm: float = 0.25,
        inertia: float = 0.035,
        mass: float = 0.141,
        u_max: float = 3.0,
        lqr_q: Sequence[float] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
        lqr_r: Sequence[float] = (1.0, 1.0),
        goal: Sequence[float] = (0.0,) * 6,
        paper_lipschitz: float = 0.9985,
    ) -> None:
        self.eta = check_range("system.eta", eta, low=0.0, low_open=True)
        self.g = check_range("system.g", g, low=0.0)
        self.arm = check_range("system.arm", arm, low=0.0, low_open=True)
        self.inertia = check_range("system.inertia", inertia, low=0.0, low_open=True)
        self.mass = check_range("system.mass", mass, low=0.0, low_open=True)
        u_max = check_range("system.u_max", u_max, low=0.0, low_open=True)
        self.u_low = np.full(2, -u_max)
        self.u_high = np.full(2, u_max)
        self.goal = np.asarray(goal, dtype=float).reshape(6)
        self.paper_lipschitz = paper_lipschitz
        q = np.asarray(lqr_q, dtype=float)
        r = np.asarray(lqr_r, dtype=float)
        if q.shape != (6,) or np.any(q <= 0):
            raise ParameterError("system.lqr_q", list(lqr_q), "6 positive numbers")
        if r.shape != (2,) or np.any(r <= 0):
            raise ParameterError("system.lqr_r", list(lqr_r), "2 positive numbers")
        self._B = self.eta * np.array(
            [[0, 0], [0, 0], [0, 0], [0, 0], [1 / self.mass, 0], [0, self.arm / self.inertia]]
        )
        self.gain, self.riccati = self._lqr(np.diag(q), np.diag(r))

    def hover_linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop ``(A, B)`` of the discretised dynamics at hover (θ = 0, v = 0)."""
        a_cont = np.zeros((6, 6))
        a_cont[0, 3] = a_cont[1, 4] = a_cont[2, 5] = 1.0
        a_cont[3, 2] = -self.g
        return np.eye(6) + self.eta * a_cont, self._B.copy()

    def _lqr(self, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gain K and Riccati matrix P of the discrete LQR about hover."""
        a, b = self.hover_linearisation()
        p = solve_discrete_are(a, b, q, r)
        # u = -K (x - goal) with K = (R + BᵀPB)⁻¹ BᵀPA
        return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a), p

    def feedback(self, x: np.ndarray) -> np.ndarray:
        """Stabiliser thrust and torque corrections ``-K (x - goal)``, shape (..., 2)."""
        return -(np.asarray(x, dtype=float) - self.goal) @ self.gain.T

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        _, _, th, vx, vz, om = np.moveaxis(x, -1, 0)
        force = self.feedback(x) + u
        c, s = np.cos(th), np.sin(th)
        rate = np.stack(
            [
                vx * c - vz * s,
                vx * s + vz * c,
                om,
                vz * om - self.g * s,
                -vx * om - self.g * c + self.g + force[..., 0] / self.mass,
                self.arm / self.inertia * force[..., 1],
            ],
            axis=-1,
        )
        return x + self.eta * rate

    def rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`System.rollout` as a compiled loop of :meth:`step`'s maths (tested equal)."""
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        return quadrotor_kernels.rollout(np.ascontiguousarray(x0),
                                         np.ascontiguousarray(u, dtype=float), self.gain,
                                         self.goal, self.eta, self.g, self.mass,
                                         self.arm / self.inertia)

    def linearise(self, rollouts: np.ndarray, u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`System.linearise` as a compiled kernel of :meth:`jac_x` and :meth:`jac_u`."""
        return quadrotor_kernels.linearise(np.ascontiguousarray(rollouts, dtype=float),
                                           np.ascontiguousarray(u, dtype=float), self.gain,
                                           self._B, self.eta, self.g)

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        _, _, th, vx, vz, om = np.moveaxis(x, -1, 0)
        c, s = np.cos(th), np.sin(th)
        jac = np.zeros((*x.shape[:-1], 6, 6))
        jac[..., 0, 2] = -vx * s - vz * c
        jac[..., 0, 3] = c
        jac[..., 0, 4] = -s
        jac[..., 1, 2] = vx * c - vz * s
        jac[..., 1, 3] = s
        jac[..., 1, 4] = c
        jac[..., 2, 5] = 1.0
        jac[..., 3, 2] = -self.g * c
        jac[..., 3, 4] = om
        jac[..., 3, 5] = vz
        jac[..., 4, 2] = self.g * s
        jac[..., 4, 3] = -om
        jac[..., 4, 5] = -vx
        jac = np.eye(6) + self.eta * jac
        # the stabiliser's linear feedback enters through the input matrix
        return jac - self._B @ self.gain

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        return np.broadcast_to(self._B, (*x.shape[:-1], 6, 2)).copy()
