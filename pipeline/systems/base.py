"""The System interface: batched dynamics and Jacobians of ``x+ = f(x, u)``."""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

__all__ = ["ErrorModel", "PathConstraints", "System", "wrap_angle"]


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles into ``(-π, π]``."""
    # π - mod(π - a, 2π) lies in (-π, π] and maps odd multiples of π to +π, in one pass
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


@dataclass(frozen=True)
class ErrorModel:
    """Exact linear dynamics of part of the error, ``e_c⁺ = L e_c + ν``, for shared inputs.

    A system that has one (:class:`~pipeline.systems.unicycle_lookahead.UnicycleLookahead`)
    gets its tube from it instead of a sampled Lipschitz constant.

    Attributes
    ----------
    L : float
        The exact contraction of the tracked error (in [0, 1)).
    sigma : float
        Sub-Gaussian parameter of ν about its conditional mean.
    n : int
        Dimension of the tracked error.
    bias : float
        Bound on the norm of ν's conditional mean, per step.
    coordinates : tuple of int
        The state coordinates the tube bounds (their error is ``e_c``).
    margin : float
        Distance of the body from the tracked point, added to every obstacle's inflation.
    source : str
        Where L comes from, in words.
    """

    L: float
    sigma: float
    n: int
    bias: float
    coordinates: tuple[int, ...]
    margin: float
    source: str


@dataclass(frozen=True)
class PathConstraints:
    """Constraints ``G X_t + H u_t <= g`` the actual state and input must keep at every t < T.

    The MPC imposes them on the nominal prediction tightened by the tube (the support of the
    tube's ball in each row's direction), so they hold for the actual state in the tube.
    """

    G: np.ndarray
    H: np.ndarray
    g: np.ndarray
    label: str


class System(ABC):
    """A discrete-time system ``x+ = f(x, u)`` with a box input set.

    Subclasses set ``name``, ``state_names``, ``input_names``, ``u_low`` and ``u_high`` and
    implement :meth:`step`, :meth:`jac_x` and :meth:`jac_u`. All three take a state of shape
    ``(..., n)`` and an input of shape ``(..., p)`` (broadcast against each other) and work on
    any leading batch shape.
    """

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    u_low: np.ndarray
    u_high: np.ndarray
    #: Lipschitz constant the paper states for this system, if any (THEORY section 6).
    paper_lipschitz: float | None = None
    #: Axis names of the plane in figures (None: the first two state names).
    plane_names: tuple[str, str] | None = None
    #: Indices of the state's angle coordinates (wrapped into (-π, π] by :meth:`wrap`).
    angle_indices: tuple[int, ...] = ()

    @property
    def n(self) -> int:
        """State dimension."""
        return len(self.state_names)

    @property
    def p(self) -> int:
        """Input dimension."""
        return len(self.input_names)

    @abstractmethod
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Nominal successor ``f(x, u)``, shape ``(..., n)``, angles wrapped."""

    @abstractmethod
    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``∂f/∂x`` at ``(x, u)``, shape ``(..., n, n)``."""

    @abstractmethod
    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``∂f/∂u`` at ``(x, u)``, shape ``(..., n, p)``."""

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Bring states to their canonical chart (the ``angle_indices`` into (-π, π])."""
        if not self.angle_indices:
            return np.asarray(x, dtype=float)
        x = np.array(x, dtype=float, copy=True)
        for i in self.angle_indices:
            x[..., i] = wrap_angle(x[..., i])
        return x

    def difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a - b`` in the state's chart (angle differences wrapped)."""
        d: np.ndarray = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        for i in self.angle_indices:
            d[..., i] = wrap_angle(d[..., i])
        return d

    def add_noise(self, states: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The actual successor of nominal successors ``states`` under noise w: ``f + w``."""
        return self.wrap(np.asarray(states, dtype=float) + w)

    def body_position(self, states: np.ndarray) -> np.ndarray:
        """Where the body is (what must avoid the obstacles): the first two coordinates."""
        return np.asarray(states, dtype=float)[..., :2]

    def error_model(self, sigma: float) -> ErrorModel | None:
        """Exact linear error dynamics under noise of parameter σ, if the system has them."""
        return None

    def path_constraints(self) -> PathConstraints | None:
        """Constraints on the actual state and input at every step, if any."""
        return None

    def exactness_residual(self, states: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        """Per-step residual of the exact error model along visited states (None: no model)."""
        return None

    def rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States under the inputs ``u`` (m, p) from each row of ``x0`` (B, n), no noise.

        Returns ``(m + 1, B, n)``. Angles are kept continuous along the rollout (each step
        is taken back to the chart of the previous state), so linearising about it never
        sees a 2π jump. Subclasses may override this with a faster loop of the same maths.
        """
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        u = np.asarray(u, dtype=float)
        states = np.empty((u.shape[0] + 1, *x0.shape))
        states[0] = x0
        for k in range(u.shape[0]):
            states[k + 1] = states[k] + self.difference(self.step(states[k], u[k]), states[k])
        return states

    def linearise(self, rollouts: np.ndarray, u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A, B, c`` of ``x_{k+1} ≈ A_k x_k + B_k u_k + c_k`` about each rollout.

        ``rollouts`` (m + 1, B, n) from :meth:`rollout` under the inputs ``u`` (m, p); returns
        A (m, B, n, n), B (m, B, n, p) and c (m, B, n) with ``c = x_{k+1} - A x_k - B u_k``.
        Subclasses may override this with a compiled kernel of the same maths.
        """
        states, after = rollouts[:-1], rollouts[1:]
        inputs = np.broadcast_to(u[:, None], (*states.shape[:2], u.shape[1]))
        A = self.jac_x(states, inputs)
        B = self.jac_u(states, inputs)
        c = after - np.einsum("kbij,kbj->kbi", A, states) - np.einsum("kbij,kbj->kbi", B, inputs)
        return A, B, c

    def input_vertices(self) -> np.ndarray:
        """The ``2**p`` vertices of the input box, shape ``(2**p, p)``."""
        return np.array(list(itertools.product(*zip(self.u_low, self.u_high, strict=True))))

    def _batch(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape[-1] != self.n:
            raise ValueError(f"{self.name}: state has {x.shape[-1]} components, expected {self.n}")
        if u.shape[-1] != self.p:
            raise ValueError(f"{self.name}: input has {u.shape[-1]} components, expected {self.p}")
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        return (np.broadcast_to(x, (*batch, self.n)), np.broadcast_to(u, (*batch, self.p)))
