"""Unicycle steered through its look-ahead point, whose error dynamics are exactly linear.

The body sits at ``p``, heading θ; the look-ahead point is ``q = p + ℓ h(θ)`` with
``h(θ) = (cos θ, sin θ)``. The state is ``(q_x, q_y, θ)`` and the input ``ũ`` is a velocity
command for q: each step the body's speed and turn rate are solved for exactly so that

    q⁺ = (1 - ηk) q + η ũ.

Writing ``a = ũ - k q`` and ``h⊥ = (-sin θ, cos θ)``, the turn of the step is
``ηω = arcsin(η h⊥·a / ℓ)`` and the speed ``ηv = η h·a + ℓ (1 - cos ηω)``; then
``q⁺ = q + η (h·a) h + ℓ sin(ηω) h⊥ = q + η a``. The inversion exists while the sideways part
of the step is at most ℓ; the body's turn per step is limited to ``max_turn`` (an actuator
limit), so it is exact while ``|η h⊥·a| <= ℓ sin(max_turn)`` and saturates beyond. Because
``h⊥·p = h⊥·q``, the condition does not depend on where the body is, only on q and θ, and
``η‖ũ - k q‖ <= ℓ sin(max_turn)`` is sufficient whatever the heading.

Consequences (README, theory; :meth:`UnicycleLookahead.error_model`):

- for two states driven by the same ũ (the noisy X and its nominal twin x), both inverted
  exactly, ``e_q⁺ = (1 - ηk) e_q + ν`` with ν the noise's effect on q: L = 1 - ηk is exact,
  whatever the headings do;
- the noise acts on the body ``(p, θ)`` (:meth:`UnicycleLookahead.add_noise`), so
  ``ν = w_p + ℓ (h(θ⁺ + w_θ) - h(θ⁺))``: √(1 + ℓ²)-Lipschitz in w, hence sub-Gaussian with
  ``σ_q² = (1 + ℓ²) σ²`` about its conditional mean, whose norm is at most ``ℓ σ² / 2``;
- ``‖p - q‖ = ℓ`` always: obstacles inflated by ``ℓ + r_q`` around the nominal q keep the
  actual body out whenever the q-error is in the tube.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.errors import ParameterError, check_range
from pipeline.systems import unicycle_lookahead_kernels
from pipeline.systems.base import ErrorModel, PathConstraints, System

__all__ = ["UnicycleLookahead"]


class UnicycleLookahead(System):
    """``q⁺ = (1 - ηk) q + η ũ`` by exact inversion of the unicycle (module docstring).

    Parameters
    ----------
    eta : float
        Step η > 0 (the paper's unicycle: 0.1).
    gain : float
        k > 0 of the built-in stabiliser ``ũ = 0 ⇒ q⁺ = (1 - ηk) q`` (toward ``goal``); ηk < 1.
        k = 0.4 makes L = 1 - ηk = 0.96, the paper's value, here exact.
    lookahead : float
        ℓ > 0, distance of the look-ahead point ahead of the body.
    max_turn : float
        Largest heading change per step, in (0, π/2] rad (ω <= max_turn / η).
    u_max : float
        Input box ``‖ũ‖∞ <= u_max``.
    goal : sequence of 2 floats
        Where the stabiliser drives q.
    sides : int
        The MPC keeps ``‖ũ - k q‖`` inside a regular polygon with this many sides inscribed
        in the disc of the solvability condition (linear constraints), >= 4.
    """

    name = "unicycle_lookahead"
    state_names = ("q_x", "q_y", "theta")
    angle_indices = (2,)
    input_names = ("u_qx", "u_qy")
    plane_names = ("x (actual: body p; nominal: look-ahead point q)", "y")

    def __init__(self, eta: float = 0.1, gain: float = 0.4, lookahead: float = 0.2,
                 max_turn: float = 1.2, u_max: float = 2.0,
                 goal: tuple[float, float] = (0.0, 0.0), sides: int = 16) -> None:
        self.eta = check_range("system.eta", eta, low=0.0, low_open=True)
        self.gain = check_range("system.gain", gain, low=0.0, low_open=True)
        if not self.eta * self.gain < 1.0:
            raise ParameterError("system.gain", gain,
                                 f"k with η k < 1 (L = 1 - η k in (0, 1)); η = {self.eta}")
        self.lookahead = check_range("system.lookahead", lookahead, low=0.0, low_open=True)
        self.max_turn = check_range("system.max_turn", max_turn, low=0.0, high=math.pi / 2,
                                    low_open=True)
        u_max = check_range("system.u_max", u_max, low=0.0, low_open=True)
        self.u_low, self.u_high = np.full(2, -u_max), np.full(2, u_max)
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.sides = check_range("system.sides", sides, low=4, integer=True)
        self.paper_lipschitz = 1.0 - self.eta * self.gain

    # --- geometry of the look-ahead point ---------------------------------------------------

    @property
    def speed_limit(self) -> float:
        """``‖ũ - k q‖`` up to which the step is exact for every heading: ``ℓ sin(max_turn)/η``."""
        return self.lookahead * math.sin(self.max_turn) / self.eta

    def body_position(self, states: np.ndarray) -> np.ndarray:
        """The body ``p = q - ℓ h(θ)`` (what must avoid the obstacles), shape (..., 2)."""
        s = np.asarray(states, dtype=float)
        heading = np.stack([np.cos(s[..., 2]), np.sin(s[..., 2])], axis=-1)
        return s[..., :2] - self.lookahead * heading

    def from_body(self, body: np.ndarray) -> np.ndarray:
        """The state ``(q, θ)`` of body states ``(p_x, p_y, θ)``."""
        b = np.asarray(body, dtype=float)
        heading = np.stack([np.cos(b[..., 2]), np.sin(b[..., 2])], axis=-1)
        return np.concatenate([b[..., :2] + self.lookahead * heading, b[..., 2:3]], axis=-1)

    def _turn(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(a, h, h⊥, sin ηω, exact)`` of a step; ``exact`` where no saturation occurs."""
        a = u - self.gain * (x[..., :2] - self.goal)
        theta = x[..., 2]
        h = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        h_perp = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
        wanted = self.eta * np.einsum("...i,...i->...", h_perp, a) / self.lookahead
        limit = math.sin(self.max_turn)
        return a, h, h_perp, np.clip(wanted, -limit, limit), np.abs(wanted) <= limit

    def body_inputs(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The body's speed v and turn rate ω that realise ũ at states x."""
        x, u = self._batch(x, u)
        a, h, _, sin_turn, _ = self._turn(x, u)
        turn = np.arcsin(sin_turn)
        speed = np.einsum("...i,...i->...", h, a) + self.lookahead * (1 - np.cos(turn)) / self.eta
        return speed, turn / self.eta

    # --- dynamics ---------------------------------------------------------------------------

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        a, h, h_perp, sin_turn, exact = self._turn(x, u)
        along = self.eta * np.einsum("...i,...i->...", h, a)
        # exact steps: q + ηa to the last bit; saturated ones: where the body actually goes
        moved = x[..., :2] + along[..., None] * h + (self.lookahead * sin_turn)[..., None] * h_perp
        q = np.where(exact[..., None], x[..., :2] + self.eta * a, moved)
        return self.wrap(np.concatenate([q, (x[..., 2] + np.arcsin(sin_turn))[..., None]], -1))

    def rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`System.rollout` as a compiled loop of :meth:`step`'s maths (equal up to
        rounding, tested): numpy's per-call overhead on 3-vectors was half of a look-ahead
        Monte Carlo's time."""
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        u = np.ascontiguousarray(u, dtype=float)
        return unicycle_lookahead_kernels.rollout(
            x0, u, self.eta, self.gain, self.lookahead, self.max_turn, float(self.goal[0]),
            float(self.goal[1]))

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        a, h, h_perp, sin_turn, exact = self._turn(x, u)
        k, eta, ell = self.gain, self.eta, self.lookahead
        J = np.zeros((*x.shape[:-1], 3, 3))
        # exact: q⁺ = (1 - ηk) q + ηũ; θ⁺ = θ + arcsin(η h⊥·a / ℓ)
        d_asin = 1.0 / np.sqrt(np.maximum(1.0 - sin_turn**2, 1e-12))
        ha = np.einsum("...i,...i->...", h, a)
        h_perp_a = np.einsum("...i,...i->...", h_perp, a)
        exact_q = (1 - eta * k) * np.eye(2)
        exact_theta_q = (-eta * k / ell * d_asin)[..., None] * h_perp
        exact_theta_theta = 1.0 - eta / ell * d_asin * ha
        # saturated: q⁺ = q + η (h·a) h ± ℓ sin(max_turn) h⊥, θ⁺ = θ ± max_turn
        outer = np.einsum("...i,...j->...ij", h, h)
        sat_q = np.eye(2) - eta * k * outer
        sat_q_theta = (eta * (h_perp_a[..., None] * h + ha[..., None] * h_perp)
                       - (ell * sin_turn)[..., None] * h)
        e = exact[..., None, None]
        J[..., :2, :2] = np.where(e, exact_q, sat_q)
        J[..., :2, 2] = np.where(exact[..., None], 0.0, sat_q_theta)
        J[..., 2, :2] = np.where(exact[..., None], exact_theta_q, 0.0)
        J[..., 2, 2] = np.where(exact, exact_theta_theta, 1.0)
        return J

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._batch(x, u)
        _, h, h_perp, sin_turn, exact = self._turn(x, u)
        eta, ell = self.eta, self.lookahead
        d_asin = 1.0 / np.sqrt(np.maximum(1.0 - sin_turn**2, 1e-12))
        J = np.zeros((*x.shape[:-1], 3, 2))
        J[..., :2, :] = np.where(exact[..., None, None], eta * np.eye(2),
                                 eta * np.einsum("...i,...j->...ij", h, h))
        J[..., 2, :] = np.where(exact[..., None], (eta / ell * d_asin)[..., None] * h_perp, 0.0)
        return J


    def add_noise(self, states: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The noise acts on the body: ``(p + w_p, θ + w_θ)``, then back to ``(q, θ)``."""
        s = np.asarray(states, dtype=float)
        body = np.concatenate([self.body_position(s), s[..., 2:3]], axis=-1) + w
        return self.wrap(self.from_body(body))

    # --- what the tube and the MPC need -----------------------------------------------------

    def error_model(self, sigma: float) -> ErrorModel:
        """The q-error's exact linear dynamics and its noise (module docstring)."""
        ell = self.lookahead
        return ErrorModel(
            L=1.0 - self.eta * self.gain, sigma=sigma * math.sqrt(1.0 + ell**2), n=2,
            bias=ell * sigma**2 / 2.0, coordinates=(0, 1), margin=ell,
            source=f"exact: 1 - η k = {1.0 - self.eta * self.gain:.6g} (look-ahead point)")

    def path_constraints(self) -> PathConstraints:
        """``‖ũ - k q‖ <= ℓ sin(max_turn)/η``, as a polygon inscribed in that disc.

        For the actual state ``‖ũ - k q_X‖ <= ‖ũ - k q_x‖ + k ‖e_q‖``: the MPC tightens each
        row by the tube (its ``k r_t``), which keeps the actual step exact inside the tube.
        """
        angles = 2 * np.pi * np.arange(self.sides) / self.sides
        normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        G = np.zeros((self.sides, 3))
        G[:, :2] = -self.gain * normals
        # n·(ũ - k (q - g)) <= c cos(π/sides): the polygon with circumradius c
        inradius = self.speed_limit * math.cos(np.pi / self.sides)
        return PathConstraints(G=G, H=normals, g=inradius - self.gain * normals @ self.goal,
                               label="look-ahead step solvable")

    def exactness_residual(self, states: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``‖q(f(X, ũ)) - q(X) - η (ũ - k (q(X) - g))‖`` per step (0: the error stays linear)."""
        states, u = np.asarray(states, dtype=float), np.asarray(u, dtype=float)
        after = self.step(states, u)[..., :2]
        linear = states[..., :2] + self.eta * (u - self.gain * (states[..., :2] - self.goal))
        result: np.ndarray = np.linalg.norm(after - linear, axis=-1)
        return result
