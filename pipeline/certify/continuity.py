"""Where f is continuous and defined: the region on which a Jacobian bound is a Lipschitz bound.

A bound ``‖S J S⁻¹‖₂ <= L`` on ``J = ∂f/∂x`` over a convex region makes L a Lipschitz
constant of f in the S-norm there only if f is continuous on the region and defined at
every point of it: across a jump (floor, a comparison, an ``if_else`` whose condition
changes sign, ``wrap`` at ±π) the Jacobian is 0 or bounded on either side while f moves by
a finite step, and where f is undefined (a square root of a negative) there is nothing to
bound. So before a certificate is issued, the successor's tape is checked on the region
the tube will actually carry:

- every instruction's :class:`~pipeline.certify.intervals.Hazard` (a possible jump, a
  possible domain error: every way a real operation can be undefined or infinite at a
  point, a division by 0 among them) is looked for on the region's box, and on halves of
  the boxes where one is flagged, up to :data:`BUDGET` sub-boxes. (An unbounded enclosure
  alone is no hazard: a freed position is unbounded, and f is affine in it.)
  A hazard that survives is real or unresolved; either way the region is refused. A
  discrete operation whose outcome is decided on every closed sub-box of a cover is
  constant on the (connected) box, so a cover with no hazard proves continuity;
- a state the Jacobian ignores (a position, where only velocities enter ∂f/∂x) is freed,
  the region unbounded in it, only if f is continuous and defined with that coordinate
  unbounded as well: ``wrap(theta)`` and ``floor(p / 10)`` have a constant Jacobian and
  jump outside any box, so their coordinate stays boxed, and its box is checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.certify.intervals import Hazard, discrete_values, enclose
from pipeline.systems.tape import JacobianTapes, Tape, outputs_reached

__all__ = ["BUDGET", "Finding", "carried_region", "findings"]

#: sub-boxes examined for a hazard before it is taken as real
BUDGET = 1 << 16
#: at most this many rounds of bisection (a real switch leaves a thin layer of flagged
#: sub-boxes, a few per round, which the budget alone would let run for tens of thousands)
ROUNDS = 60
#: points where the discrete operations are evaluated first: two outcomes seen is a switch
POINTS = 512


@dataclass(frozen=True)
class Finding:
    """A hazard that survives subdivision, with where.

    Attributes
    ----------
    hazard : Hazard
    outputs : frozenset[int]
        The entries of f it flows into.
    centre : numpy.ndarray
        The centre of a sub-box where it persists (a point of ``(x, u)``).
    """

    hazard: Hazard
    outputs: frozenset[int]
    centre: np.ndarray

    def describe(self, tapes: JacobianTapes) -> str:
        """One clause: which declared expression, what may happen, and near which point."""
        n = tapes.jacobian.shape_out[0]
        fields = tapes.fields or tuple(f"f[{i}]" for i in range(n))
        where = ", ".join(fields[i] for i in sorted(self.outputs)) or "f"
        what = self.hazard.describe()
        point = ", ".join(f"{name} = {value:.6g}" for name, value
                          in zip(tapes.names, self.centre, strict=True)
                          if np.isfinite(value))
        return f"{where}: {what} (near {point})" if point else f"{where}: {what}"


def findings(tape: Tape, low: np.ndarray, high: np.ndarray, *, budget: int = BUDGET,
             limit: int = 3) -> list[Finding]:
    """The hazards of ``tape`` that survive bisection of the box ``[low, high]``.

    Parameters
    ----------
    tape : Tape
        The successor's tape (inputs ``(x, u)``).
    low, high : (n + p,) arrays
        The box; ``±inf`` where unbounded (never bisected).
    budget : int
        At most this many sub-boxes are evaluated.
    limit : int
        At most this many findings (distinct instructions) are returned.

    Returns
    -------
    list of Finding
        Empty when f is continuous and defined on every sub-box of a cover.
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    finite = np.isfinite(low) & np.isfinite(high)
    width = np.where(finite, np.maximum(high - low, np.finfo(float).tiny), 1.0)
    reached = outputs_reached(tape)
    seen = _seen_at_points(tape, low, high, reached)
    if seen:
        return seen[:limit]
    boxes_lo, boxes_hi = low[None].copy(), high[None].copy()
    evaluated = 0
    for _ in range(ROUNDS):
        _, _, hazards = enclose(tape, boxes_lo, boxes_hi)
        evaluated += boxes_lo.shape[0]
        flagged = np.zeros(boxes_lo.shape[0], dtype=bool)
        for where in hazards.values():
            flagged |= where
        if not flagged.any():
            return []
        # halve each flagged box along its widest finite coordinate (relative to the box)
        relative = np.where(finite, (boxes_hi - boxes_lo) / width, -1.0)[flagged]
        axis = np.argmax(relative, axis=1)
        divisible = relative[np.arange(axis.size), axis] > 0.0
        if evaluated + 2 * int(flagged.sum()) > budget or not divisible.all():
            return _report(hazards, boxes_lo, boxes_hi, reached, limit)
        lo, hi = boxes_lo[flagged], boxes_hi[flagged]
        rows = np.arange(axis.size)
        middle = (lo[rows, axis] + hi[rows, axis]) / 2
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[rows, axis] = middle
        right_lo[rows, axis] = middle
        boxes_lo, boxes_hi = np.concatenate([lo, right_lo]), np.concatenate([left_hi, hi])
    return _report(hazards, boxes_lo, boxes_hi, reached, limit)


def _seen_at_points(tape: Tape, low: np.ndarray, high: np.ndarray,
                    reached: tuple[frozenset[int], ...]) -> list[Finding]:
    """Hazards shown real at points of the box: a discrete operation with two different
    values, or a domain error at a point. (Cheap, and decisive where f truly switches,
    which bisection alone can only approach.)"""
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(low), low, np.where(np.isfinite(high), high - 1e6, -1e6))
    hi = np.where(np.isfinite(high), high, np.where(np.isfinite(low), low + 1e6, 1e6))
    points = rng.uniform(lo, hi, (POINTS, low.size))
    # an unbounded coordinate also at growing magnitudes (wrap and floor switch out there)
    magnitudes = np.array([0.0, 1.0, 10.0, 1e3, 1e6])
    for i in np.flatnonzero(~(np.isfinite(low) & np.isfinite(high))):
        if np.isfinite(low[i]):
            ladder = low[i] + magnitudes
        elif np.isfinite(high[i]):
            ladder = high[i] - magnitudes
        else:
            ladder = np.concatenate([magnitudes, -magnitudes[1:]])
        points[:ladder.size * 8, i] = np.repeat(ladder, 8)
    corners = np.where(rng.random((64, low.size)) < 0.5, lo, hi)
    points = np.concatenate([points, corners, ((lo + hi) / 2)[None]])
    values, hazards = discrete_values(tape, points)
    found = []
    for number, value in sorted(values.items()):
        defined = ~np.isnan(value)
        if defined.any() and np.unique(value[defined]).size > 1:
            op = tape.instructions[number].op
            row = int(np.flatnonzero(defined & (value != value[defined][0]))[0])
            found.append(Finding(Hazard(number, op, "jump"), reached[number], points[row]))
    for hazard, where in sorted(hazards.items(), key=lambda item: item[0].instruction):
        if where.any():
            found.append(Finding(hazard, reached[hazard.instruction],
                                 points[int(np.flatnonzero(where)[0])]))
    return found


def _report(hazards: dict[Hazard, np.ndarray], boxes_lo: np.ndarray, boxes_hi: np.ndarray,
            reached: tuple[frozenset[int], ...], limit: int) -> list[Finding]:
    with np.errstate(invalid="ignore"):
        centres = np.where(np.isfinite(boxes_lo) & np.isfinite(boxes_hi),
                           (boxes_lo + boxes_hi) / 2, np.nan)
    result = []
    for hazard, where in sorted(hazards.items(), key=lambda item: item[0].instruction):
        if where.any():
            row = int(np.flatnonzero(where)[0])
            result.append(Finding(hazard, reached[hazard.instruction], centres[row]))
    return result[:limit]


def carried_region(tapes: JacobianTapes, low: np.ndarray, high: np.ndarray, n: int,
                   *, budget: int = BUDGET) -> tuple[np.ndarray, np.ndarray]:
    """The box of ``(x, u)`` a certificate on ``[low, high]`` holds on: the states the
    Jacobian ignores freed (±inf) where f stays continuous and defined with them unbounded
    (module docstring), the rest as given.

    Parameters
    ----------
    tapes : JacobianTapes
    low, high : (n + p,) arrays
        The declared box (states, then U).
    n : int
        The number of states (inputs are never freed: U is the input box).
    budget : int

    Returns
    -------
    low, high : (n + p,) arrays
    """
    low, high = np.asarray(low, dtype=float).copy(), np.asarray(high, dtype=float).copy()
    candidates = [i for i in range(n) if tapes.dependence[i] == "none"
                  and (np.isfinite(low[i]) or np.isfinite(high[i]))]

    def freed(chosen: list[int]) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = low.copy(), high.copy()
        lo[chosen], hi[chosen] = -np.inf, np.inf
        return lo, hi

    if not candidates or not findings(tapes.successor, *freed(candidates), budget=budget,
                                      limit=1):
        return freed(candidates)
    # one at a time: keep each coordinate whose freeing leaves f continuous
    chosen: list[int] = []
    for i in candidates:
        if not findings(tapes.successor, *freed([*chosen, i]), budget=budget, limit=1):
            chosen.append(i)
    return freed(chosen)
