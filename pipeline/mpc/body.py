"""The point the MPC keeps clear of the obstacles: two of the states, or a declared body.

The convex restriction, the verification of a plan and the handover set all ask the same
three things of the body: where it is at each state, how obstacles are inflated around it
(the erosion), and the obstacle rows ``n·p >= o`` as rows on the states.

- :class:`PlanarBody`: the body is two states (the paper's systems, and a declared system
  without ``body``). The obstacles are inflated by the tube's shadow on those states
  (:class:`~pipeline.erosion.Erosion`), and a row on the body is a row on the two states.
- :class:`DeclaredBody`: the body is a map ``p(x)`` of the states (a pole's tip). The error of
  the body is at most ``κ r_t`` in the plane whenever the state error is in the tube, with κ
  certified on the tube's region (:func:`pipeline.certify.body.body_gain`), so the obstacles
  are inflated by discs of radius ``κ r_t``. A row ``n·p(x) >= o`` is linearised about the
  reference state, ``n·(p(x̄) + ∂p/∂x(x̄)(x - x̄)) >= o``, on the states the body depends on.
  The linearisation is not a restriction: a plan is applied only when its exact nominal
  rollout keeps ``p(x)`` clear (:meth:`SetErosionMPC.verified`), so Thm 1 keeps holding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from pipeline.certify import CertificateError
from pipeline.certify.body import BodyGain, body_gain
from pipeline.erosion import Erosion
from pipeline.errors import ParameterError
from pipeline.geometry import Obstacle
from pipeline.systems import DeclaredSystem, System

__all__ = ["Body", "DeclaredBody", "PlanarBody", "body_of"]


class Body:
    """What the MPC asks of the body (see the module docstring)."""

    #: the states a row on the body reads (the columns of ``lift``'s normals)
    columns: tuple[int, ...]
    #: how the obstacles are inflated around the body's points at each time
    erosion: Erosion

    def points(self, states: np.ndarray) -> np.ndarray:
        """Where the body is at states (..., n), shape (..., 2)."""
        raise NotImplementedError

    def jacobian(self, states: np.ndarray) -> np.ndarray:
        """``∂p/∂x`` at states (K, n), shape (K, 2, n)."""
        raise NotImplementedError

    def lift(self, normals: np.ndarray, offsets: np.ndarray, states: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``normals[k, j]·p >= offsets[k, j]`` on the body about ``states[k]`` as rows
        on the states: ``(K, J, len(columns))`` normals and ``(K, J)`` offsets."""
        raise NotImplementedError

    def halfspaces(self, obstacles: Sequence[Obstacle], states: np.ndarray,
                   times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The eroded obstacles' supporting rows at the body of each state, on the states."""
        normals, offsets = self.erosion.halfspaces(obstacles, self.points(states), times)
        return self.lift(normals, offsets, states)

    def clearance(self, obstacles: Sequence[Obstacle], states: np.ndarray,
                  times: np.ndarray) -> np.ndarray:
        """Signed distance of the body at each state to the eroded obstacles, (K,)."""
        return self.erosion.clearance(obstacles, self.points(states), times)

    @property
    def reach(self) -> np.ndarray:
        """Radius of a disc around the body's error set at each time."""
        return self.erosion.reach


@dataclass(frozen=True, eq=False)
class PlanarBody(Body):
    """The body is the states ``erosion.position`` (module docstring)."""

    erosion: Erosion

    @property
    def columns(self) -> tuple[int, ...]:  # type: ignore[override]
        """The two position states."""
        return tuple(self.erosion.position)

    def points(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(states)[..., list(self.erosion.position)]

    def jacobian(self, states: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(states)
        select = np.eye(states.shape[-1])[list(self.erosion.position)]
        return np.broadcast_to(select, (states.shape[0], *select.shape))

    def lift(self, normals: np.ndarray, offsets: np.ndarray, states: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        return normals, offsets


@dataclass(frozen=True, eq=False)
class DeclaredBody(Body):
    """A declared body ``p(x)`` (module docstring).

    Attributes
    ----------
    system : DeclaredSystem
    erosion : Erosion
        Euclidean discs of radius ``κ r_t`` around the body.
    certificate : BodyGain
        κ and the states the body depends on.
    """

    system: DeclaredSystem
    erosion: Erosion
    certificate: BodyGain

    @property
    def columns(self) -> tuple[int, ...]:  # type: ignore[override]
        """The states the body depends on."""
        return self.certificate.columns

    def points(self, states: np.ndarray) -> np.ndarray:
        return self.system.body_position(states)

    def jacobian(self, states: np.ndarray) -> np.ndarray:
        return self.system.body_jacobian(np.atleast_2d(states))

    def lift(self, normals: np.ndarray, offsets: np.ndarray, states: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        states = np.atleast_2d(states)
        columns = list(self.columns)
        P = self.system.body_jacobian(states)[:, :, columns]         # (K, 2, c)
        rows = np.einsum("kji,kic->kjc", normals, P)
        # n·(p(x̄) + P (x - x̄)) >= o  <=>  (n P)·x >= o - n·p(x̄) + (n P)·x̄
        shift = (np.einsum("kji,ki->kj", normals, self.points(states))
                 - np.einsum("kjc,kc->kj", rows, states[:, columns]))
        return rows, offsets - shift


def _root_inverse(weight: np.ndarray | None) -> np.ndarray | None:
    """``W^{-1/2}`` of the tube's norm (None: the Euclidean norm)."""
    if weight is None:
        return None
    values, vectors = np.linalg.eigh(0.5 * (weight + weight.T))
    return (vectors / np.sqrt(values)) @ vectors.T


def _check_periodic(system: DeclaredSystem, samples: int = 64) -> None:
    """Refuse a body that changes when an angle state wraps by 2π.

    The states are wrapped (``angles:``), and the tube measures the wrapped difference, so the
    body must be a function of the angle on the circle: else it jumps where the state wraps.
    """
    rng = np.random.default_rng(0)
    states = rng.uniform(-3.0, 3.0, (samples, system.n))
    for i in system.angle_indices:
        for turn in (-2.0 * np.pi, 2.0 * np.pi):
            moved = states.copy()
            moved[:, i] += turn
            jump = float(np.max(np.abs(system.body_position(moved)
                                       - system.body_position(states))))
            if jump > 1e-9 * (1.0 + float(np.max(np.abs(system.body_position(states))))):
                raise ParameterError("system.body", "a declared body",
                                     f"a body that is periodic in the angle "
                                     f"{system.state_names[i]} (it moves by {jump:.3g} when "
                                     f"the angle turns by 2π, and the angle is wrapped)")


def body_of(system: System, erosion: Erosion) -> Body:
    """The body the MPC protects for ``system`` under the tube ``erosion``.

    Raises
    ------
    ParameterError
        ``system.body``, when a declared body's gain cannot be certified on the tube's region
        (with the reason), or the tube bounds only some coordinates or adds a margin.
    """
    if not (isinstance(system, DeclaredSystem) and system.body_declared):
        return PlanarBody(erosion)
    if erosion.coordinates is not None or erosion.margin:
        raise ParameterError("system.body", "a declared body",
                             f"a tube on the whole state without a margin (this tube "
                             f"bounds coordinates {erosion.coordinates} and adds "
                             f"{erosion.margin})")
    tapes = system.body_tapes()
    assert tapes is not None  # body_declared
    _check_periodic(system)
    low, high = erosion.region if erosion.region is not None else (
        np.full(system.n, -np.inf), np.full(system.n, np.inf))
    try:
        certificate = body_gain(tapes, low, high, _root_inverse(erosion.weight))
    except CertificateError as error:
        raise ParameterError("system.body", "a declared body",
                             f"a body whose motion in the tube can be bounded on the tube's "
                             f"region: {error}") from None
    discs = replace(erosion, radii=certificate.gain * erosion.radii, weight=None,
                    position=(0, 1), coordinates=None)
    return DeclaredBody(system=system, erosion=discs, certificate=certificate)
