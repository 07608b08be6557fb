"""Interval evaluation of a :class:`~pipeline.systems.tape.Tape`, rounded outward.

Every slot of the tape holds an interval ``[lo, hi]`` per item of a batch (numpy arrays of
shape ``(N,)``), and each instruction maps intervals to an interval that contains every value
the real operation takes on them (the natural interval extension).

Why the enclosures are rigorous
-------------------------------
- ``+ - * /`` and ``sqrt`` are correctly rounded in IEEE 754 double precision (an error of at
  most half an ulp), so moving each computed end one ulp outward (``numpy.nextafter``) covers
  the exact result.
- The transcendental functions (sin, exp, ...) come from numpy's loops, whose documented
  worst error is 4 ulp (its SIMD implementations from SVML, numpy/numpy#19478; glibc's are
  within 1-2 ulp). Their ends are moved outward by 8 ulp (relative ``2**-49``) plus the
  smallest normal number, then one ulp more.
- Extrema inside an interval (sin, cos, cosh, x², |x|, atan2's corners) are found from the
  function's shape, with the critical points tested on an interval enlarged by a margin, so
  an extremum is never missed by rounding of π.
- A NaN end (0 · ∞, a domain error) becomes the whole line: never a silently narrow result.

Each evaluation can also report where the *function itself* may jump inside an item's box
(floor, ceil, sign or a comparison whose outcome is not decided, atan2 across its branch
cut): a Jacobian says nothing about the Lipschitz constant across a jump.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from pipeline.systems.tape import Tape

__all__ = ["UnsupportedOperation", "enclose"]

_INF = np.inf
#: relative widening of a transcendental function's ends (8 ulp) and an absolute floor
_REL = 2.0**-49
_ABS = np.finfo(float).tiny
#: margin on the tests "does this interval contain a critical point"
_CRITICAL_MARGIN = 1e-9
_TWO_PI = 2.0 * math.pi
#: the smallest positive double: what 0 becomes when rounded outward
_TINIEST = np.nextafter(0.0, 1.0)

Interval = tuple[np.ndarray, np.ndarray]


class UnsupportedOperation(ValueError):
    """A tape instruction with no interval extension here."""


def _clean(lo: np.ndarray, hi: np.ndarray) -> Interval:
    # a NaN end means the extension could not bound the value: the whole line
    return np.where(np.isnan(lo), -_INF, lo), np.where(np.isnan(hi), _INF, hi)


def _rounded(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Ends of a correctly rounded operation, one ulp outward."""
    lo, hi = _clean(lo, hi)
    return np.nextafter(lo, -_INF), np.nextafter(hi, _INF)


def _libm(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Ends computed by a library function (at most 4 ulp off), 8 ulp and then 1 more out."""
    lo, hi = _clean(lo, hi)
    with np.errstate(invalid="ignore", over="ignore"):
        lo = lo - (np.abs(lo) * _REL + _ABS)
        hi = hi + (np.abs(hi) * _REL + _ABS)
    return np.nextafter(lo, -_INF), np.nextafter(hi, _INF)


def _hull_of(*values: np.ndarray) -> Interval:
    stacked = np.stack(values)
    with np.errstate(invalid="ignore"):
        nan = np.isnan(stacked).any(axis=0)
        lo, hi = stacked.min(axis=0), stacked.max(axis=0)
    return np.where(nan, -_INF, lo), np.where(nan, _INF, hi)


# --- arithmetic -----------------------------------------------------------------------------

def _rounded_sum(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Ends of a sum or difference, one ulp outward except a zero: a floating-point sum is 0
    only when the operands cancel exactly (a zero that moved past 0 would make every later
    division by the interval unbounded)."""
    lo, hi = _rounded(lo, hi)
    return np.where(lo == -_TINIEST, 0.0, lo), np.where(hi == _TINIEST, 0.0, hi)


def _add(a: Interval, b: Interval) -> Interval:
    return _rounded_sum(a[0] + b[0], a[1] + b[1])


def _sub(a: Interval, b: Interval) -> Interval:
    return _rounded_sum(a[0] - b[1], a[1] - b[0])


def _product(x: np.ndarray, y: np.ndarray) -> Interval:
    """One product, one ulp outward, but exact where a factor is exactly 0."""
    with np.errstate(invalid="ignore", over="ignore"):
        p = x * y
    zero = (x == 0.0) | (y == 0.0)
    lo, hi = _rounded(p, p)
    return np.where(zero, 0.0, lo), np.where(zero, 0.0, hi)


def _mul(a: Interval, b: Interval) -> Interval:
    ends = [_product(x, y) for x in a for y in b]
    return _hull_of(*(lo for lo, _ in ends))[0], _hull_of(*(hi for _, hi in ends))[1]


def _div(a: Interval, b: Interval) -> Interval:
    zero_inside = (b[0] <= 0.0) & (b[1] >= 0.0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lo, hi = _hull_of(a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1])
    lo, hi = _rounded(lo, hi)
    return np.where(zero_inside, -_INF, lo), np.where(zero_inside, _INF, hi)


def _inv(a: Interval) -> Interval:
    one = np.ones_like(a[0])
    return _div((one, one), a)


def _neg(a: Interval) -> Interval:
    return -a[1], -a[0]


def _twice(a: Interval) -> Interval:
    return _rounded(2.0 * a[0], 2.0 * a[1])


def _even(a: Interval, f: Callable, rounding: Callable) -> Interval:
    """An even function increasing in |x|: min at the point of [lo, hi] nearest 0."""
    lo, hi = a
    with np.errstate(invalid="ignore", over="ignore"):
        at_lo, at_hi = f(lo), f(hi)
        straddles = (lo <= 0.0) & (hi >= 0.0)
        low = np.where(straddles, f(np.zeros_like(lo)), np.minimum(at_lo, at_hi))
        high = np.maximum(at_lo, at_hi)
    return rounding(low, high)


def _sq(a: Interval) -> Interval:
    lo, hi = _even(a, np.square, _rounded)
    return np.maximum(lo, 0.0), hi


def _fabs(a: Interval) -> Interval:
    return _even(a, np.abs, lambda lo, hi: _clean(lo, hi))


def _increasing(f: Callable, rounding: Callable = _libm,
                domain: tuple[float, float] | None = None) -> Callable[[Interval], Interval]:
    """The extension of a non-decreasing function (its arguments clipped to its domain)."""

    def apply(a: Interval) -> Interval:
        lo, hi = a
        outside = np.zeros(lo.shape, dtype=bool)
        if domain is not None:
            outside = (hi < domain[0]) | (lo > domain[1])
            lo, hi = np.clip(lo, *domain), np.clip(hi, *domain)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            lo, hi = rounding(f(lo), f(hi))
        # entirely outside the domain: no value to bound, so the whole line (flagged NaN)
        return np.where(outside, -_INF, lo), np.where(outside, _INF, hi)

    return apply


def _decreasing(f: Callable, domain: tuple[float, float]) -> Callable[[Interval], Interval]:
    increasing = _increasing(lambda v: -f(v), domain=domain)
    return lambda a: _neg(increasing(a))


def _contains_phase(lo: np.ndarray, hi: np.ndarray, phase: float) -> np.ndarray:
    """Whether [lo, hi], enlarged by a margin, holds a point ``phase + 2kπ``."""
    margin = _CRITICAL_MARGIN * np.maximum(1.0, np.abs(lo) + np.abs(hi))
    k = np.ceil((lo - margin - phase) / _TWO_PI)
    return phase + k * _TWO_PI <= hi + margin


def _periodic(f: Callable, peak: float, trough: float) -> Callable[[Interval], Interval]:
    """sin or cos: the ends' values, or ±1 where a peak or trough lies inside."""

    def apply(a: Interval) -> Interval:
        lo, hi = a
        finite = np.isfinite(lo) & np.isfinite(hi)
        safe_lo, safe_hi = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
        low, high = _libm(np.minimum(f(safe_lo), f(safe_hi)), np.maximum(f(safe_lo), f(safe_hi)))
        wide = ~finite | (safe_hi - safe_lo >= _TWO_PI)
        high = np.where(wide | _contains_phase(safe_lo, safe_hi, peak), 1.0, high)
        low = np.where(wide | _contains_phase(safe_lo, safe_hi, trough), -1.0, low)
        return np.maximum(low, -1.0), np.minimum(high, 1.0)

    return apply


def _tan(a: Interval) -> Interval:
    lo, hi = a
    finite = np.isfinite(lo) & np.isfinite(hi)
    safe_lo, safe_hi = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    pole = (~finite | (safe_hi - safe_lo >= math.pi)
            | _contains_phase(safe_lo, safe_hi, math.pi / 2)
            | _contains_phase(safe_lo, safe_hi, -math.pi / 2))
    low, high = _libm(np.tan(safe_lo), np.tan(safe_hi))
    return np.where(pole, -_INF, low), np.where(pole, _INF, high)


def _cosh(a: Interval) -> Interval:
    lo, hi = _even(a, np.cosh, _libm)
    return np.maximum(lo, 1.0), hi


def _atan2(y: Interval, x: Interval) -> Interval:
    """atan2 over a box: the corners' angles where the box is off the branch cut and the
    origin (the angle is then monotone along the box's edges), else [-π, π]."""
    corners = [np.arctan2(yy, xx) for yy in y for xx in x]
    lo, hi = _libm(*_hull_of(*corners))
    margin = _CRITICAL_MARGIN
    cut = (x[0] < margin) & (y[0] <= margin) & (y[1] >= -margin)
    return np.where(cut, -math.pi - 1e-12, np.maximum(lo, -math.pi - 1e-12)), \
        np.where(cut, math.pi + 1e-12, np.minimum(hi, math.pi + 1e-12))


def _atan2_jumps(y: Interval, x: Interval) -> np.ndarray:
    # across the negative x axis atan2 jumps by 2π
    return (x[0] < 0.0) & (y[0] <= 0.0) & (y[1] >= 0.0)


def _power(a: Interval, b: Interval) -> Interval:
    """x**c: exact shape for a constant integer c, else exp(c log x) with x > 0."""
    point = (b[0] == b[1]) & np.isfinite(b[0])
    c = np.where(point, b[0], 0.0)
    integer = point & (np.round(c) == c)
    lo, hi = a
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # integer exponents: monotone in x (odd), or in |x| (even); negative ones through 1/x
        even = integer & (np.abs(np.round(c)) % 2 == 0)
        magnitude_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
        magnitude_hi = np.maximum(np.abs(lo), np.abs(hi))
        base_lo = np.where(even, magnitude_lo, lo)
        base_hi = np.where(even, magnitude_hi, hi)
        at_lo, at_hi = np.power(base_lo, c), np.power(base_hi, c)
        int_lo, int_hi = _libm(np.minimum(at_lo, at_hi), np.maximum(at_lo, at_hi))
        # a negative integer power of an interval holding 0 is unbounded
        pole = integer & (c < 0) & (lo <= 0) & (hi >= 0)
        int_lo, int_hi = np.where(pole, -_INF, int_lo), np.where(pole, _INF, int_hi)
        general_lo, general_hi = _exp(_mul(b, _log(a)))
    return np.where(integer, int_lo, general_lo), np.where(integer, int_hi, general_hi)


_exp = _increasing(np.exp)
_log = _increasing(np.log, domain=(0.0, _INF))


def _monotone2(f: Callable) -> Callable[[Interval, Interval], Interval]:
    """A function non-decreasing in both arguments and exact (fmin, fmax)."""
    return lambda a, b: (f(a[0], b[0]), f(a[1], b[1]))


# --- logic (0/1 valued) ---------------------------------------------------------------------

def _decided(true: np.ndarray, false: np.ndarray) -> Interval:
    """[1, 1] where certainly true, [0, 0] where certainly false, else [0, 1]."""
    return np.where(false, 0.0, np.where(true, 1.0, 0.0)), np.where(true, 1.0,
                                                                    np.where(false, 0.0, 1.0))


def _truth(a: Interval) -> tuple[np.ndarray, np.ndarray]:
    """(certainly nonzero, certainly zero)."""
    return (a[0] > 0) | (a[1] < 0), (a[0] == 0) & (a[1] == 0)


def _lt(a: Interval, b: Interval) -> Interval:
    return _decided(a[1] < b[0], a[0] >= b[1])


def _le(a: Interval, b: Interval) -> Interval:
    return _decided(a[1] <= b[0], a[0] > b[1])


def _eq(a: Interval, b: Interval) -> Interval:
    same_point = (a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0])
    return _decided(same_point, (a[1] < b[0]) | (b[1] < a[0]))


def _ne(a: Interval, b: Interval) -> Interval:
    return _not(_eq(a, b))


def _not(a: Interval) -> Interval:
    nonzero, zero = _truth(a)
    return _decided(zero, nonzero)


def _and(a: Interval, b: Interval) -> Interval:
    (a_true, a_false), (b_true, b_false) = _truth(a), _truth(b)
    return _decided(a_true & b_true, a_false | b_false)


def _or(a: Interval, b: Interval) -> Interval:
    (a_true, a_false), (b_true, b_false) = _truth(a), _truth(b)
    return _decided(a_true | b_true, a_false & b_false)


def _if_else_zero(c: Interval, a: Interval) -> Interval:
    nonzero, zero = _truth(c)
    undecided = ~nonzero & ~zero
    lo = np.where(zero, 0.0, np.where(undecided, np.minimum(a[0], 0.0), a[0]))
    hi = np.where(zero, 0.0, np.where(undecided, np.maximum(a[1], 0.0), a[1]))
    return lo, hi


_UNARY: dict[str, Callable[[Interval], Interval]] = {
    "NEG": _neg, "TWICE": _twice, "SQ": _sq, "INV": _inv, "FABS": _fabs,
    "SQRT": _increasing(np.sqrt, rounding=_rounded, domain=(0.0, _INF)),
    "EXP": _exp, "LOG": _log,
    "SIN": _periodic(np.sin, math.pi / 2, -math.pi / 2),
    "COS": _periodic(np.cos, 0.0, math.pi),
    "TAN": _tan,
    "ASIN": _increasing(np.arcsin, domain=(-1.0, 1.0)),
    "ACOS": _decreasing(np.arccos, domain=(-1.0, 1.0)),
    "ATAN": _increasing(np.arctan),
    "SINH": _increasing(np.sinh), "COSH": _cosh, "TANH": _increasing(np.tanh),
    "SIGN": _increasing(np.sign, rounding=_clean),
    "FLOOR": _increasing(np.floor, rounding=_clean),
    "CEIL": _increasing(np.ceil, rounding=_clean),
    "NOT": _not,
}
_BINARY: dict[str, Callable[[Interval, Interval], Interval]] = {
    "ADD": _add, "SUB": _sub, "MUL": _mul, "DIV": _div, "ATAN2": _atan2,
    "POW": _power, "CONSTPOW": _power,
    "FMIN": _monotone2(np.minimum), "FMAX": _monotone2(np.maximum),
    "LT": _lt, "LE": _le, "EQ": _eq, "NE": _ne, "AND": _and, "OR": _or,
    "IF_ELSE_ZERO": _if_else_zero,
}
#: operations whose value can jump: their outcome undecided on a box means a possible jump
_STEP_OPERATIONS = frozenset({"SIGN", "FLOOR", "CEIL", "LT", "LE", "EQ", "NE"})

#: operations whose value is 0 or 1
_LOGIC = frozenset({"LT", "LE", "EQ", "NE", "NOT", "AND", "OR"})

#: the operations :func:`enclose` extends
SUPPORTED = frozenset(_UNARY) | frozenset(_BINARY) | {"INPUT", "OUTPUT", "CONST"}


def enclose(tape: Tape, lo: np.ndarray, hi: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Interval enclosure of ``tape`` on a batch of boxes.

    Parameters
    ----------
    tape : Tape
    lo, hi : (N, tape.n_in) arrays
        The boxes, one per row (``lo <= hi``; a point where ``lo == hi``).

    Returns
    -------
    out_lo, out_hi : (N, tape.n_out) arrays
        Rigorous bounds on every output entry over each box.
    jumps : dict[str, (N,) bool array]
        For each discontinuous operation of the tape, the boxes on which its value may
        jump (an undecided comparison, floor, ceil or sign; atan2 across its branch cut).

    Raises
    ------
    UnsupportedOperation
        For an instruction with no extension here (naming it).
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    count = lo.shape[0]
    slots: list[Interval | None] = [None] * tape.slots
    out_lo = np.empty((count, tape.n_out))
    out_hi = np.empty((count, tape.n_out))
    jumps: dict[str, np.ndarray] = {}

    def flag(name: str, where: np.ndarray) -> None:
        jumps[name] = jumps.get(name, np.zeros(count, dtype=bool)) | where

    # which slots hold a 0/1 value, and which hold the sum of two of them (by write number:
    # slots are reused), for CasADi's derivative of fmin and fmax, c / (c + c'), c and c'
    # comparisons: with intervals c / ([0, 1] + [0, 1]) would divide by [0, 2]
    written = [-1] * tape.slots
    boolean: set[int] = set()
    boolean_sums: dict[int, tuple[int, int]] = {}
    def slot(index: int) -> Interval:
        value = slots[index]
        assert value is not None, "a tape reads only slots it has written"
        return value

    for number, instruction in enumerate(tape.instructions):
        op, args = instruction.op, instruction.inputs
        if op == "DIV" and written[args[1]] in boolean_sums and \
                written[args[0]] in boolean_sums[written[args[1]]]:
            numerator = slot(args[0])
            # c / (c + c') with c, c' in {0, 1} (0/0 is undefined) lies in [0, 1]
            value = (np.where(numerator[0] >= 1.0, 0.5, 0.0),
                     np.where(numerator[1] <= 0.0, 0.0, 1.0))
            slots[instruction.output] = value
            written[instruction.output] = number
            continue
        if op == "INPUT":
            column = args[0]
            value = (lo[:, column].copy(), hi[:, column].copy())
        elif op == "CONST":
            value = (np.full(count, instruction.constant), np.full(count, instruction.constant))
        elif op == "OUTPUT":
            out_lo[:, instruction.output], out_hi[:, instruction.output] = slot(args[0])
            continue
        elif op in _UNARY:
            value = _UNARY[op](slot(args[0]))
        elif op in _BINARY:
            a, b = slot(args[0]), slot(args[1])
            value = _BINARY[op](a, b)
            if op == "ATAN2":
                flag(op, _atan2_jumps(a, b))
        else:
            raise UnsupportedOperation(f"no interval extension of CasADi's OP_{op}")
        if op in _STEP_OPERATIONS:
            flag(op, value[0] != value[1])
        if op in _LOGIC:
            boolean.add(number)
        if op == "ADD" and written[args[0]] in boolean and written[args[1]] in boolean:
            boolean_sums[number] = (written[args[0]], written[args[1]])
        slots[instruction.output] = value
        written[instruction.output] = number
    return out_lo, out_hi, jumps
