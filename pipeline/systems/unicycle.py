"""Unicycle with the Aicardi et al. (1995) polar-coordinate stabiliser (paper eq. "sys: uni")."""

from __future__ import annotations

import numpy as np

from pipeline.errors import check_range
from pipeline.systems import unicycle_kernels
from pipeline.systems.base import System, wrap_angle

__all__ = ["Unicycle"]

# Below this distance from the goal the polar angle is undefined: the stabiliser stops driving.
_AT_GOAL = unicycle_kernels.AT_GOAL
# Below this |α| use the Taylor series of sin(2α)/(2α) and its derivative.
_SMALL_ALPHA = unicycle_kernels.SMALL_ALPHA


class Unicycle(System):
    """``X+ = X + η [(v_st + u1) cos θ, (v_st + u1) sin θ, ω_st + u2]``.

    The stabiliser (THEORY section 5) steers to ``goal`` with heading 0:
    ``e = ‖p - goal‖``, ``φ = atan2(-(p_y - g_y), -(p_x - g_x))``, ``α = wrap(φ - θ)``,
    ``v_st = γ cos(α) e``, ``ω_st = k α + γ cos(α) (sin α / α) (α + h φ)``.

    Parameters
    ----------
    eta : float
        Discretisation step η > 0 (paper: 0.1).
    gamma, k, h : float
        Stabiliser gains, all > 0.
    u_max : float
        Input box ``‖u‖∞ <= u_max`` (paper: 2).
    goal : sequence of 2 floats
        Goal position (paper: the origin).
    paper_lipschitz : float
        The Lipschitz constant the paper states (0.96), kept for ``lipschitz: paper``.

    Notes
    -----
    The law is singular at the goal (φ undefined; there we set φ = 0 and stop the radial
    term) and jumps where α crosses ±π; ``jac_x`` is the derivative away from both sets.
    """

    name = "unicycle"
    state_names = ("p_x", "p_y", "theta")
    angle_indices = (2,)
    input_names = ("u_v", "u_omega")

    def __init__(
        self,
        eta: float = 0.1,
        gamma: float = 0.4,
        k: float = 1.0,
        h: float = 1.0,
        u_max: float = 2.0,
        goal: tuple[float, float] = (0.0, 0.0),
        paper_lipschitz: float = 0.96,
    ) -> None:
        self.eta = check_range("system.eta", eta, low=0.0, low_open=True)
        self.gamma = check_range("system.gamma", gamma, low=0.0, low_open=True)
        self.k = check_range("system.k", k, low=0.0, low_open=True)
        self.h = check_range("system.h", h, low=0.0, low_open=True)
        u_max = check_range("system.u_max", u_max, low=0.0, low_open=True)
        self.u_low = np.full(2, -u_max)
        self.u_high = np.full(2, u_max)
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.paper_lipschitz = paper_lipschitz

    # --- stabiliser ------------------------------------------------------------------------

    def _polar(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        dx = x[..., 0] - self.goal[0]
        dy = x[..., 1] - self.goal[1]
        e = np.hypot(dx, dy)
        at_goal = e < _AT_GOAL
        phi = np.where(at_goal, 0.0, np.arctan2(-dy, -dx))
        alpha = wrap_angle(phi - x[..., 2])
        return dx, dy, e, at_goal, phi, alpha

    @staticmethod
    def _sinc_cos(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``c(α) = cos α sin α / α = sin 2α / 2α`` and ``c'(α)``, safe at α = 0."""
        small = np.abs(alpha) < _SMALL_ALPHA
        safe = np.where(small, 1.0, alpha)
        c = np.where(small, 1.0 - 2.0 * alpha**2 / 3.0, np.sin(2 * safe) / (2 * safe))
        dc = np.where(
            small,
            -4.0 * alpha / 3.0 + 8.0 * alpha**3 / 15.0,
            (2 * safe * np.cos(2 * safe) - np.sin(2 * safe)) / (2 * safe**2),
        )
        return c, dc

    def stabiliser(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stabilising speed and turn rate ``(v_st, ω_st)`` at states ``x`` of shape (..., 3)."""
        _, _, e, _, phi, alpha = self._polar(np.asarray(x, dtype=float))
        c = np.sinc(2.0 * alpha / np.pi)  # = sin 2α / 2α = cos α sin α / α, exact at α = 0
        v = self.gamma * np.cos(alpha) * e
        omega = self.k * alpha + self.gamma * c * (alpha + self.h * phi)
        return v, omega

    # --- dynamics --------------------------------------------------------------------------

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        v, omega = self.stabiliser(x)
        speed = v + u[..., 0]
        theta = x[..., 2]
        out = x + self.eta * np.stack(
            [speed * np.cos(theta), speed * np.sin(theta), omega + u[..., 1]], axis=-1
        )
        return self.wrap(out)

    def _parameters(self) -> tuple[float, ...]:
        return (self.eta, self.gamma, self.k, self.h, float(self.goal[0]), float(self.goal[1]))

    def rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`System.rollout` as a compiled loop of :meth:`step`'s maths.

        The MPC rolls out two states over m steps a few times per step; numpy's per-call
        overhead on 3-vectors made that most of a step's time. Equal to the generic rollout
        up to rounding (tested).
        """
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        u = np.ascontiguousarray(u, dtype=float)
        return unicycle_kernels.rollout(x0, u, *self._parameters())

    def linearise(self, rollouts: np.ndarray, u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`System.linearise` as a compiled kernel of :meth:`jac_x` and :meth:`jac_u`."""
        return unicycle_kernels.linearise(np.ascontiguousarray(rollouts, dtype=float),
                                          np.ascontiguousarray(u, dtype=float),
                                          *self._parameters())

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        dx, dy, e, at_goal, phi, alpha = self._polar(x)
        c, dc = self._sinc_cos(alpha)
        safe_e = np.where(at_goal, 1.0, e)
        zero = np.zeros_like(e)
        # Gradients w.r.t. (p_x, p_y, θ); zero at the goal, where e is not differentiable.
        grad_e = np.where(at_goal[..., None], 0.0, np.stack([dx / safe_e, dy / safe_e, zero], -1))
        grad_phi = np.where(
            at_goal[..., None], 0.0, np.stack([-dy / safe_e**2, dx / safe_e**2, zero], -1)
        )
        grad_alpha = grad_phi - np.array([0.0, 0.0, 1.0])
        cos_a, sin_a = np.cos(alpha), np.sin(alpha)
        grad_v = self.gamma * (cos_a[..., None] * grad_e - (e * sin_a)[..., None] * grad_alpha)
        grad_omega = (
            (self.k + self.gamma * dc * (alpha + self.h * phi) + self.gamma * c)[..., None]
            * grad_alpha
            + (self.gamma * c * self.h)[..., None] * grad_phi
        )
        theta = x[..., 2]
        speed = self.gamma * cos_a * e + u[..., 0]
        cos_t, sin_t = np.cos(theta), np.sin(theta)
        e_theta = np.array([0.0, 0.0, 1.0])
        rows = np.stack(
            [
                cos_t[..., None] * grad_v - (speed * sin_t)[..., None] * e_theta,
                sin_t[..., None] * grad_v + (speed * cos_t)[..., None] * e_theta,
                grad_omega,
            ],
            axis=-2,
        )
        return np.eye(3) + self.eta * rows

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        theta = x[..., 2]
        zero, one = np.zeros_like(theta), np.ones_like(theta)
        rows = np.stack(
            [np.stack([np.cos(theta), zero], -1), np.stack([np.sin(theta), zero], -1),
             np.stack([zero, one], -1)],
            axis=-2,
        )
        return self.eta * rows

