"""Planar quadrotor with hover feed-forward and an LQR stabiliser about the goal."""

from __future__ import annotations

import itertools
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
        result: np.ndarray = -(np.asarray(x, dtype=float) - self.goal) @ self.gain.T
        return result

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
        result: np.ndarray = jac - self._B @ self.gain
        return result

    def certificate_states(self, low: Sequence[float | None], high: Sequence[float | None],
                           spacing: float) -> tuple[np.ndarray, float]:
        """The states where the box's contraction supremum is sought, and the θ step.

        ``∂f/∂x`` does not depend on p or u, and for fixed θ it is affine in (v_x, v_z, θ̇):
        the contraction, a norm of an affine map, is convex there and peaks at the box's 8
        (v, θ̇) vertices. Returns those vertices on a θ grid of at most ``spacing`` (p = 0),
        shape (8 · grid points, 6), and the grid's actual step h.

        Raises
        ------
        ParameterError
            If θ, v_x, v_z or θ̇ is unbounded in the box.
        """
        low, high = self._bounded_box(low, high)
        steps = max(1, int(np.ceil((high[2] - low[2]) / spacing)))
        thetas = np.linspace(low[2], high[2], steps + 1)
        corners = np.array(list(itertools.product(*[(low[i], high[i]) for i in (3, 4, 5)])))
        states = np.zeros((thetas.size * len(corners), 6))
        states[:, 2] = np.repeat(thetas, len(corners))
        states[:, 3:] = np.tile(corners, (thetas.size, 1))
        return states, (high[2] - low[2]) / steps

    def _bounded_box(self, low: Sequence[float | None], high: Sequence[float | None]
                     ) -> tuple[list[float], list[float]]:
        """The box's ends as floats (the position's unbounded ends as nan), after checking
        that θ, v_x, v_z and θ̇ are bounded."""
        given = {"low": list(low), "high": list(high)}
        for i in range(2, 6):
            lo, hi = low[i], high[i]
            if lo is None or hi is None or not float(lo) <= float(hi):
                raise ParameterError("bound.box", given,
                                     f"finite bounds low <= high on {self.state_names[i]} "
                                     "(the certificate needs θ, v_x, v_z and θ̇ bounded)")
        return ([np.nan if v is None else float(v) for v in low],
                [np.nan if v is None else float(v) for v in high])

    def certify_contraction(self, M: np.ndarray, low: Sequence[float | None],
                            high: Sequence[float | None], spacing: float) -> dict[str, float]:
        """A certified bound on ``sup ‖M^{1/2} ∂f/∂x M^{-1/2}‖₂`` over a box of states, all u.

        The supremum over (v, θ̇) is attained at the box's vertices
        (:meth:`certificate_states`). Over θ, a grid of step h leaves every θ within h/2 of a
        grid point, and ``‖∂J/∂θ‖₂ <= ‖∂J/∂θ‖_F = η sqrt(v_x² + v_z² + 2 + g²)``, so between
        grid points the contraction grows by at most ``sqrt(cond M) η sqrt(v̄_x² + v̄_z² + 2 +
        g²) h/2``. Returns ``L`` (grid maximum plus that margin), ``grid_max``, ``margin``
        and ``jacobians`` (how many were evaluated).

        Raises
        ------
        ParameterError
            If θ, v_x, v_z or θ̇ is unbounded in the box.
        """
        states, h = self.certificate_states(low, high, spacing)
        low, high = self._bounded_box(low, high)
        jacobians = self.jac_x(states, np.zeros(2))
        w, v = np.linalg.eigh(M)
        root, inverse_root = (v * np.sqrt(w)) @ v.T, (v / np.sqrt(w)) @ v.T
        grid_max = float(np.linalg.norm(root @ jacobians @ inverse_root, ord=2,
                                        axis=(-2, -1)).max())
        speed = max(abs(low[3]), abs(high[3]))**2 + max(abs(low[4]), abs(high[4]))**2
        margin = float(np.sqrt(w.max() / w.min()) * self.eta * np.sqrt(speed + 2 + self.g**2)
                       * h / 2)
        return {"L": grid_max + margin, "grid_max": grid_max, "margin": margin,
                "jacobians": float(jacobians.shape[0])}

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        return np.broadcast_to(self._B, (*x.shape[:-1], 6, 2)).copy()
