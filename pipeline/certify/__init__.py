"""Certified contraction bounds: ``sup ‖S ∂f/∂x S⁻¹‖₂`` over a box, proved rather than sampled.

:mod:`~pipeline.certify.intervals` evaluates a system's Jacobian tape on intervals, rounded
outward; :mod:`~pipeline.certify.contraction` turns those enclosures into a certified bound by
vertex enumeration (coordinates the Jacobian is affine in) and branch and bound (the rest).
This module ties them to a :class:`~pipeline.systems.System`: ``lipschitz: certified`` (the
Euclidean L, S = I) and ``bound=liu_certified`` (the L_M of a fitted metric, S = M^½) use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.certify.continuity import carried_region
from pipeline.certify.contraction import Certificate, CertificateError, certify
from pipeline.certify.intervals import UnsupportedOperation, enclose
from pipeline.errors import ParameterError, check_range
from pipeline.systems import System
from pipeline.systems.tape import JacobianTapes

__all__ = ["Certificate", "CertificateError", "CertificateSettings", "certified_region",
           "certify", "certify_system", "enclose", "supports"]


@dataclass(frozen=True)
class CertificateSettings:
    """When the branch and bound stops.

    Attributes
    ----------
    tol : float
        Stop once the certified bound is within ``tol`` of the largest sampled value.
    budget : int
        At most this many sub-boxes (then the bound is still certified, with its gap).
    second_order : bool
        Also bound each sub-box to second order (:mod:`pipeline.certify.contraction`): for
        an f of smooth operations only; tighter on wide sub-boxes, dearer per sub-box.
    """

    tol: float = 1e-4
    budget: int = 20_000
    second_order: bool = False

    @classmethod
    def parse(cls, raw: object, field: str) -> CertificateSettings:
        """Validate ``{tol, budget, second_order}`` (missing keys: the defaults)."""
        if raw is None:
            return cls()
        allowed = "{tol: > 0, budget: integer >= 1, second_order: true or false}"
        if not isinstance(raw, dict) or set(raw) - {"tol", "budget", "second_order"}:
            raise ParameterError(field, raw, allowed)
        default = cls()
        second_order = raw.get("second_order", default.second_order)
        if not isinstance(second_order, bool):
            raise ParameterError(f"{field}.second_order", second_order, "true or false")
        return cls(tol=check_range(f"{field}.tol", raw.get("tol", default.tol), low=0.0,
                                   low_open=True),
                   budget=check_range(f"{field}.budget", raw.get("budget", default.budget),
                                      low=1, integer=True),
                   second_order=second_order)


def supports(system: System) -> bool:
    """Whether ``system`` exposes the symbolic Jacobian a certificate needs."""
    return callable(getattr(system, "jacobian_tapes", None))


def _tapes(system: System) -> JacobianTapes:
    """The declared system's Jacobian tapes (``supports(system)`` checked first)."""
    tapes: JacobianTapes = getattr(system, "jacobian_tapes")()  # noqa: B009 - not on System
    return tapes


def _finite_box(low: Sequence[float | None], high: Sequence[float | None]
                ) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([-np.inf if v is None else float(v) for v in low]),
            np.array([np.inf if v is None else float(v) for v in high]))


def certify_system(system: System, low: Sequence[float | None], high: Sequence[float | None],
                   *, field: str, settings: CertificateSettings = CertificateSettings(),
                   factor: np.ndarray | None = None, rows: Sequence[int] | None = None
                   ) -> Certificate:
    """:func:`certify` on ``system``'s tapes over the state box and all of its U.

    Parameters
    ----------
    system : System
        A system with ``jacobian_tapes()`` (a declared one).
    low, high : sequences of n floats or None (unbounded)
    field : str
        The config field the box came from (named in errors).
    settings : CertificateSettings
    factor : array, optional
        S = M^½ of a metric (identity: the Euclidean L).
    rows : sequence of int, optional
        Bound the principal block of these states only.

    Raises
    ------
    ParameterError
        The system has no symbolic Jacobian, or the box cannot be certified (why, in one
        line: an unbounded coordinate, a jump of f, an operation with no interval extension).
    """
    if not supports(system):
        raise ParameterError(field, "certified", f"a declared system (the certificate needs "
                             f"a symbolic Jacobian; {system.name} is a hand-written class)")
    lo, hi = _finite_box(low, high)
    try:
        curvature = (getattr(system, "curvature_tape")()  # noqa: B009 - not on System
                     if settings.second_order else None)
        return certify(_tapes(system), lo, hi, system.u_low, system.u_high,
                       factor=factor, rows=rows, tol=settings.tol, budget=settings.budget,
                       curvature=curvature)
    except (CertificateError, UnsupportedOperation) as error:
        raise ParameterError(field, {"low": [None if not np.isfinite(v) else float(v)
                                             for v in lo],
                                     "high": [None if not np.isfinite(v) else float(v)
                                              for v in hi]},
                             f"a box the certificate can bound for {system.name}: "
                             f"{error}") from None


def certified_region(system: System, low: Sequence[float | None],
                     high: Sequence[float | None]) -> tuple[np.ndarray, np.ndarray]:
    """The state box the MPC must keep the actual state in for a certificate to hold: the
    certified box in every state the Jacobian depends on, unbounded in the others where f
    stays continuous and defined without them bounded (the region
    :attr:`Certificate.region_low` / ``region_high`` of :func:`certify_system` on the same
    box)."""
    lo, hi = _finite_box(low, high)
    box_low = np.concatenate([lo, np.asarray(system.u_low, dtype=float)])
    box_high = np.concatenate([hi, np.asarray(system.u_high, dtype=float)])
    region_low, region_high = carried_region(_tapes(system), box_low, box_high, system.n)
    return region_low[:system.n], region_high[:system.n]
