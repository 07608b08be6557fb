"""Paired rollouts: the noisy system X and its nominal twin x, driven by the same inputs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.mpc.base import Controller, StepResult
from pipeline.noise import NoiseModel
from pipeline.systems import System

__all__ = ["ClosedLoop", "Policy", "closed_loop", "error_norms", "zero_policy"]

#: A feedback ``u_t = policy(X_t, t)`` on a batch of measured states, shape (N, n) -> (N, p).
Policy = Callable[[np.ndarray, int], np.ndarray]


def zero_policy(system: System) -> Policy:
    """The stabiliser alone: ``u = 0`` (every system's stabiliser is inside f)."""
    zeros = np.zeros(system.p)

    def policy(states: np.ndarray, t: int) -> np.ndarray:
        return np.broadcast_to(zeros, (states.shape[0], system.p))

    return policy


def error_norms(
    system: System,
    noise: NoiseModel,
    x0: np.ndarray,
    T: int,
    n_trajectories: int,
    rng: np.random.Generator,
    policy: Policy | None = None,
    weight: np.ndarray | None = None,
) -> np.ndarray:
    """Simulate ``N`` pairs ``X_{t+1} = f(X_t, u_t) + w_t``, ``x_{t+1} = f(x_t, u_t)``.

    With ``weight`` (a metric M, n × n) the norms are ``sqrt(eᵀ M e)`` of the whole error,
    the norm a metric tube bounds.

    The input ``u_t = policy(X_t, t)`` is a feedback of the measured state and is applied to
    both, as in the paper (Sec. III-D), so ``e_t = X_t - x_t`` evolves with the open-loop f.

    Returns
    -------
    numpy.ndarray
        Norms ``‖X_t - x_t‖`` (angle differences wrapped; only the coordinates of the
        system's exact error model if it has one), shape ``(N, T + 1)``; only the
        norms are kept so that long horizons stay small in memory. ``e_0 = 0``.
    """
    policy = policy or zero_policy(system)
    model = system.error_model(noise.sigma)
    tracked = slice(None) if model is None else list(model.coordinates)
    X = np.broadcast_to(np.asarray(x0, dtype=float), (n_trajectories, system.n)).copy()
    x = X.copy()
    norms = np.zeros((n_trajectories, T + 1))
    for t in range(T):
        u = policy(X, t)
        X = system.add_noise(system.step(X, u), noise.sample(rng, n_trajectories))
        x = system.step(x, u)
        e = system.difference(X, x)
        if weight is None:
            norms[:, t + 1] = np.linalg.norm(e[:, tracked], axis=-1)
        else:
            norms[:, t + 1] = np.sqrt(np.maximum(np.einsum("bi,ij,bj->b", e, weight, e), 0.0))
    return norms


@dataclass(frozen=True)
class ClosedLoop:
    """One closed-loop trajectory under a controller.

    Attributes
    ----------
    X, x : (T + 1, n) arrays
        The noisy state and its nominal twin (``x_{t+1} = f(x_t, u_t)``).
    u : (T, p) array
        Inputs applied to both.
    steps : list
        The controller's per-step results (``StepResult``), one per t < T.
    """

    X: np.ndarray
    x: np.ndarray
    u: np.ndarray
    steps: list[StepResult]


def closed_loop(system: System, controller: Controller, noise: NoiseModel | None,
                x0: np.ndarray, T: int, rng: np.random.Generator) -> ClosedLoop:
    """Run ``controller.step(X_t, x_t, t)`` for t = 0..T-1 with shared inputs.

    ``noise=None`` runs the noise-free loop (then X = x). The controller is reset first.
    """
    controller.reset()
    X = np.empty((T + 1, system.n))
    x = np.empty((T + 1, system.n))
    u = np.empty((T, system.p))
    X[0] = x[0] = system.wrap(np.asarray(x0, dtype=float))
    steps = []
    no_noise = np.zeros(system.n)
    for t in range(T):
        result = controller.step(X[t], x[t], t)
        steps.append(result)
        u[t] = result.u
        w = noise.sample(rng, ()) if noise is not None else no_noise
        X[t + 1] = system.add_noise(system.step(X[t], u[t]), w)
        x[t + 1] = system.step(x[t], u[t])
    return ClosedLoop(X=X, x=x, u=u, steps=steps)
