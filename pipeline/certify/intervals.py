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

Each evaluation also reports the :class:`Hazard` s on each item's box: where the *function
itself* may jump (floor, ceil, sign, a comparison or boolean operator whose outcome is not
decided, an ``if_else`` whose condition may change sign, atan2 across its branch cut or at
the origin), and where an operation may be applied outside its domain (a square root or
logarithm of a negative, asin of more than 1, a division by an interval holding 0, a
negative base to a non-integer power, tan at a pole). A Jacobian says nothing about the
Lipschitz constant across a jump, or where f is not defined.

Pieces
------
A tape with comparisons, ``sign``, ``floor`` or ``if_else`` takes, on a box where such a
*discrete* value is undecided, a value for each of its possible outcomes. Evaluated with
the outcome as an interval ([0, 1]), the enclosure is the interval hull of the pieces,
which stays wide however small the box (every box on the switch holds both pieces).
:func:`enclose_pieces` evaluates each outcome separately instead: a piece fixes the
outcome and encloses what the tape gives with it over the whole box, a superset of the
points where that outcome holds. The pieces of a box together cover every point of it, and
each shrinks to its own one-sided limit on the switch: the certificate takes the largest
norm over pieces, which converges to the supremum instead of the hull's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.systems.tape import Tape, producers, value_numbers

__all__ = ["Hazard", "UnsupportedOperation", "discrete_values", "enclose", "enclose_pieces"]

_INF = np.inf
#: relative widening of a transcendental function's ends (8 ulp) and an absolute floor
_REL = 2.0**-49
_ABS = np.finfo(float).tiny
#: margin on the tests "does this interval contain a critical point"
_CRITICAL_MARGIN = 1e-9
_TWO_PI = 2.0 * math.pi
#: the smallest positive double: what 0 becomes when rounded outward
_TINIEST = np.nextafter(0.0, 1.0)
_MAX = np.finfo(float).max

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
    """Ends computed by a library function (at most 4 ulp off), 8 ulp and then 1 more out.

    An end that overflowed stays sound: a lower end of +inf (exp(710)) becomes the largest
    double (the true value lies above it), an upper end of -inf (log(0)) the most negative;
    other infinite ends stay infinite (never NaN, as ``inf - inf`` would give)."""
    lo, hi = _clean(lo, hi)
    lo = np.where(lo == _INF, _MAX, lo)
    hi = np.where(hi == -_INF, -_MAX, hi)
    with np.errstate(invalid="ignore", over="ignore"):
        lo = np.where(np.isfinite(lo), lo - (np.abs(lo) * _REL + _ABS), lo)
        hi = np.where(np.isfinite(hi), hi + (np.abs(hi) * _REL + _ABS), hi)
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
    # across the negative x axis atan2 jumps by 2π, and at the origin it has no limit
    return (x[0] <= 0.0) & (y[0] <= 0.0) & (y[1] >= 0.0)


def _power(a: Interval, b: Interval) -> Interval:
    """x**y: the exact shape for a constant integer exponent, else the hull over the base's
    parts: exp(y log x) on x >= 0 (0 included: 0**y is 0, 1 or inf), and on x < 0, where
    only integer exponents give real values, ±|x|**k over the integers k of the exponent."""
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
        # the base's part x >= 0
        nonnegative = hi >= 0
        positive = (np.maximum(lo, 0.0), np.maximum(hi, 0.0))
        pos_lo, pos_hi = _exp(_mul(b, _log_closed(positive)))
        # the base's part x < 0: integer exponents k in [ceil(y_lo), floor(y_hi)] only
        k_lo, k_hi = np.ceil(b[0]), np.floor(b[1])
        negative = (lo < 0) & (k_lo <= k_hi)
        magnitude = (np.maximum(-hi, 0.0), np.maximum(-lo, 0.0))
        bound = _exp(_mul((k_lo, k_hi), _log_closed(magnitude)))[1]
        neg_lo, neg_hi = -bound, bound
        general_lo = np.minimum(np.where(nonnegative, pos_lo, _INF),
                                np.where(negative, neg_lo, _INF))
        general_hi = np.maximum(np.where(nonnegative, pos_hi, -_INF),
                                np.where(negative, neg_hi, -_INF))
        # no real value at all (a negative base, no integer exponent): the whole line
        undefined = ~nonnegative & ~negative
        general_lo = np.where(undefined, -_INF, general_lo)
        general_hi = np.where(undefined, _INF, general_hi)
    return np.where(integer, int_lo, general_lo), np.where(integer, int_hi, general_hi)


def _power_outside(a: Interval, b: Interval) -> np.ndarray:
    """Where x**y may be undefined on the box: a negative base with an exponent that is not
    one integer, or a base of 0 with a negative exponent."""
    point = (b[0] == b[1]) & np.isfinite(b[0])
    integer = point & (np.round(np.where(point, b[0], 0.0)) == b[0])
    return ((a[0] < 0) & ~integer) | ((a[0] <= 0) & (a[1] >= 0) & (b[0] < 0))


def _log_closed(a: Interval) -> Interval:
    """log on [lo, hi] with lo >= 0, log(0) = -inf (what x**y needs at a base of 0)."""
    with np.errstate(divide="ignore"):
        lo, hi = _libm(np.log(a[0]), np.log(a[1]))
    return np.where(a[0] == 0.0, -_INF, lo), np.where(a[1] == 0.0, -_INF, hi)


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
#: operations whose value can jump where their outcome is undecided on a box
_STEP_OPERATIONS = frozenset({"SIGN", "FLOOR", "CEIL", "LT", "LE", "EQ", "NE", "NOT", "AND",
                              "OR"})
#: operations whose value is 0 or 1
_LOGIC = frozenset({"LT", "LE", "EQ", "NE", "NOT", "AND", "OR"})
#: operations with finitely many values: a piece per outcome (:func:`enclose_pieces`);
#: IF_ELSE_ZERO's outcome is whether its condition is nonzero
_DISCRETE = frozenset({"SIGN", "FLOOR", "CEIL", "IF_ELSE_ZERO"}) | _LOGIC
#: floor and ceil are split into pieces only where they take at most this many values
_MAX_OUTCOMES = 4
#: no undecided discrete value on a box (keys are value numbers >= 0, or -1 - one)
_NO_NODE = np.iinfo(np.int64).min


def _outside_domain(op: str, args: list[Interval]) -> np.ndarray | None:
    """Where ``op`` may be applied outside its domain on each box (None: defined everywhere)."""
    if not args:
        return None
    a = args[0]
    if op == "SQRT":
        return a[0] < 0.0
    if op == "LOG":
        return a[0] <= 0.0
    if op in ("ASIN", "ACOS"):
        return (a[0] < -1.0) | (a[1] > 1.0)
    if op == "INV":
        return (a[0] <= 0.0) & (a[1] >= 0.0)
    if op == "DIV":
        return (args[1][0] <= 0.0) & (args[1][1] >= 0.0)
    if op in ("POW", "CONSTPOW"):
        return _power_outside(a, args[1])
    if op == "TAN":
        finite = np.isfinite(a[0]) & np.isfinite(a[1])
        lo, hi = np.where(finite, a[0], 0.0), np.where(finite, a[1], 0.0)
        return (~finite | (hi - lo >= math.pi) | _contains_phase(lo, hi, math.pi / 2)
                | _contains_phase(lo, hi, -math.pi / 2))
    return None


#: the operations :func:`enclose` extends
SUPPORTED = frozenset(_UNARY) | frozenset(_BINARY) | {"INPUT", "OUTPUT", "CONST"}


@dataclass(frozen=True)
class Hazard:
    """An instruction of a tape that may break a Lipschitz argument on a box.

    Attributes
    ----------
    instruction : int
        Its number in the tape.
    op : str
        Its operation (CasADi's name: ``FLOOR``, ``LT``, ``IF_ELSE_ZERO``, ``SQRT``, ...).
    kind : str
        ``"jump"`` (its value may jump inside the box) or ``"domain"`` (it may be applied
        outside its domain there).
    """

    instruction: int
    op: str
    kind: str

    def describe(self) -> str:
        """A few words: what may happen, and at which operation."""
        name = _READABLE.get(self.op, self.op.lower())
        if self.op == "CONST":
            return f"{name} (such as sqrt(-0.01) or 1 / (a - a))"
        if self.kind == "jump":
            return f"{name} may switch"
        return f"{name} may be undefined"


_READABLE = {"CONST": "a constant folded from the expression is not a finite number",
             "LT": "a comparison <", "LE": "a comparison <=", "EQ": "a comparison ==",
             "NE": "a comparison !=", "NOT": "'not'", "AND": "'and'", "OR": "'or'",
             "IF_ELSE_ZERO": "an if_else (or 'a if c else b') condition",
             "POW": "a power", "CONSTPOW": "a power", "DIV": "a division", "INV": "a division",
             "ATAN2": "atan2"}


@dataclass(frozen=True)
class _Pattern:
    """CasADi's derivative of fmin and fmax: ``c / (c + c')`` with ``c = (p <= q)`` and
    ``c' = (q <= p)``: never both false, so the value is 1, 0, or 1/2 at a tie."""

    numerator: int
    other: int


def _patterns(tape: Tape, reads: tuple[tuple[int, ...], ...], same: tuple[int, ...]
              ) -> dict[int, _Pattern]:
    """The instructions computing ``c / (c + c')`` of two complementary comparisons
    (``same``: each instruction's value number)."""
    instructions = tape.instructions
    found = {}
    for number, instruction in enumerate(instructions):
        if instruction.op != "DIV":
            continue
        numerator, denominator = reads[number]
        if denominator < 0 or instructions[denominator].op != "ADD":
            continue
        first, second = reads[denominator]
        if numerator not in (first, second):
            continue
        other = second if numerator == first else first
        if instructions[numerator].op == "LE" and instructions[other].op == "LE" and \
                [same[r] for r in reads[numerator]] == [same[r] for r in reads[other][::-1]]:
            found[number] = _Pattern(numerator=numerator, other=other)
    return found


def _outcomes(op: str, value: Interval, condition: Interval | None) -> np.ndarray:
    """(N, _MAX_OUTCOMES) the values a discrete operation may take on each box (NaN-padded;
    fewer than two: decided, or too many to split)."""
    count = value[0].shape[0]
    table = np.full((count, _MAX_OUTCOMES), np.nan)
    if op == "IF_ELSE_ZERO":
        assert condition is not None
        nonzero, zero = _truth(condition)
        undecided = ~nonzero & ~zero
        table[undecided, 0], table[undecided, 1] = 0.0, 1.0
        return table
    lo, hi = value
    with np.errstate(invalid="ignore"):
        start, stop = np.ceil(lo), np.floor(hi)
        few = np.isfinite(start) & np.isfinite(stop) & (stop - start < _MAX_OUTCOMES) & \
            (stop > start)
    for j in range(_MAX_OUTCOMES):
        table[:, j] = np.where(few & (start + j <= stop), start + j, np.nan)
    return table


@dataclass
class _Evaluation:
    lo: np.ndarray
    hi: np.ndarray
    hazards: dict[Hazard, np.ndarray]
    #: per box: the key of the first undecided discrete value (an instruction's value
    #: number, or -1 - the value number of a condition whose truth it is; NO_NODE: none)
    #: and its outcomes
    open_node: np.ndarray
    outcomes: np.ndarray
    #: per box: the forced outcomes contradict each other (a piece with no points)
    empty: np.ndarray
    #: per discrete instruction: its value's lower end on each box (on a point: its value;
    #: for an if_else, whether its condition holds)
    discrete: dict[int, np.ndarray]


def _evaluate(tape: Tape, lo: np.ndarray, hi: np.ndarray,
              force: dict[int, np.ndarray] | None = None) -> _Evaluation:
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    count = lo.shape[0]
    force = force or {}
    reads = producers(tape)
    same = value_numbers(tape)
    patterns = _patterns(tape, reads, same)
    values: list[Interval | None] = [None] * len(tape.instructions)
    out_lo = np.empty((count, tape.n_out))
    out_hi = np.empty((count, tape.n_out))
    hazards: dict[Hazard, np.ndarray] = {}
    open_node = np.full(count, _NO_NODE)
    outcomes = np.full((count, _MAX_OUTCOMES), np.nan)
    empty = np.zeros(count, dtype=bool)
    discrete: dict[int, np.ndarray] = {}

    def flag(number: int, op: str, kind: str, where: np.ndarray) -> None:
        key = Hazard(number, op, kind)
        hazards[key] = hazards.get(key, np.zeros(count, dtype=bool)) | where

    def read(number: int) -> Interval:
        value = values[number]
        assert value is not None, "a tape reads only values it has written"
        return value

    for number, instruction in enumerate(tape.instructions):
        op = instruction.op
        args = [read(r) for r in reads[number]]
        if op == "INPUT":
            column = instruction.inputs[0]
            value = (lo[:, column].copy(), hi[:, column].copy())
        elif op == "CONST":
            value = (np.full(count, instruction.constant), np.full(count, instruction.constant))
            if not math.isfinite(instruction.constant):
                # CasADi folds sqrt(-0.01) or x / (a - a) into a NaN or infinite constant
                flag(number, op, "domain", np.ones(count, dtype=bool))
        elif op == "OUTPUT":
            out_lo[:, instruction.output], out_hi[:, instruction.output] = args[0]
            continue
        elif number in patterns:
            pattern = patterns[number]
            c, other = read(pattern.numerator), read(pattern.other)
            # the outcomes (c, c') possible on the box, (0, 0) excluded: c + c' >= 1
            c_can = (c[0] <= 0.0, c[1] >= 1.0)      # (may be 0, may be 1)
            o_can = (other[0] <= 0.0, other[1] >= 1.0)
            may_one = c_can[1] & o_can[0]
            may_half = c_can[1] & o_can[1]
            may_zero = c_can[0] & o_can[1]
            empty |= ~(may_one | may_half | may_zero)
            value = (np.where(may_zero, 0.0, np.where(may_half, 0.5, 1.0)),
                     np.where(may_one, 1.0, np.where(may_half, 0.5, 0.0)))
        elif op in _UNARY:
            value = _UNARY[op](args[0])
        elif op in _BINARY:
            value = _BINARY[op](args[0], args[1])
            if op == "ATAN2":
                flag(number, op, "jump", _atan2_jumps(args[0], args[1]))
        else:
            raise UnsupportedOperation(f"no interval extension of CasADi's OP_{op}")
        outside = _outside_domain(op, args)
        if outside is not None:
            flag(number, op, "domain", outside)
        if op in _DISCRETE:
            condition = args[0] if op == "IF_ELSE_ZERO" else None
            possible = _outcomes(op, value, condition)
            if op == "IF_ELSE_ZERO":
                # no jump where the branch is exactly 0: both outcomes give 0
                branch_zero = (args[1][0] == 0.0) & (args[1][1] == 0.0)
                flag(number, op, "jump", ~np.isnan(possible[:, 1]) & ~branch_zero)
            else:
                flag(number, op, "jump", value[0] != value[1])
            # outcomes are fixed per value: a comparison computed twice takes one outcome,
            # and an if_else and a 'not' of the same condition share its truth
            truth_of = op in ("IF_ELSE_ZERO", "NOT")
            key = -1 - same[reads[number][0]] if truth_of else same[number]
            forced = force.get(key)
            if forced is not None:
                chosen = ~np.isnan(forced)
                if op == "IF_ELSE_ZERO":
                    # the outcome is the condition's truth: the branch's value, or 0
                    truth = chosen & (np.where(chosen, forced, 0.0) == 1.0)
                    zero = chosen & ~truth
                    branch = args[1]
                    value = (np.where(zero, 0.0, np.where(truth, branch[0], value[0])),
                             np.where(zero, 0.0, np.where(truth, branch[1], value[1])))
                else:
                    # 'not' is forced by its operand's truth t: its value is 1 - t
                    point = 1.0 - forced if op == "NOT" else forced
                    value = (np.where(chosen, point, value[0]),
                             np.where(chosen, point, value[1]))
                possible[chosen] = np.nan
            discrete[number] = (_truth(args[0])[0].astype(float) if op == "IF_ELSE_ZERO"
                                else value[0])
            first = (open_node == _NO_NODE) & ~np.isnan(possible[:, 1])
            open_node[first] = key
            outcomes[first] = possible[first]
        values[number] = value
    return _Evaluation(out_lo, out_hi, hazards, open_node, outcomes, empty, discrete)


def enclose(tape: Tape, lo: np.ndarray, hi: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, dict[Hazard, np.ndarray]]:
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
    hazards : dict[Hazard, (N,) bool array]
        For each instruction that may jump or leave its domain, the boxes where it may.

    Raises
    ------
    UnsupportedOperation
        For an instruction with no extension here (naming it).
    """
    evaluation = _evaluate(tape, lo, hi)
    return evaluation.lo, evaluation.hi, evaluation.hazards


def discrete_values(tape: Tape, points: np.ndarray
                    ) -> tuple[dict[int, np.ndarray], dict[Hazard, np.ndarray]]:
    """The value of every discrete instruction at each point (for an if_else: whether its
    condition holds), and the hazards flagged at the points (on a point only a domain
    error, or atan2 on its cut, is flagged).

    Parameters
    ----------
    tape : Tape
    points : (N, tape.n_in) array

    Returns
    -------
    values : dict[int, (N,) array]
        Per discrete instruction (by number).
    hazards : dict[Hazard, (N,) bool array]
    """
    evaluation = _evaluate(tape, points, points)
    return evaluation.discrete, evaluation.hazards


def enclose_pieces(tape: Tape, lo: np.ndarray, hi: np.ndarray, *, max_pieces: int = 64
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Enclosures of ``tape`` on a batch of boxes, one per piece (module docstring).

    Each box is split, outcome by outcome of its undecided discrete operations in tape
    order, into at most ``max_pieces`` pieces; past that, the remaining ones stay intervals
    (sound, wider). Pieces whose forced outcomes contradict each other (both comparisons of
    an fmin's derivative false) hold no point and are dropped.

    Parameters
    ----------
    tape : Tape
    lo, hi : (N, tape.n_in) arrays
    max_pieces : int

    Returns
    -------
    out_lo, out_hi : (P, tape.n_out) arrays
        The pieces' enclosures: together they hold every value of the tape on the boxes.
    owner : (P,) int array
        The box each piece belongs to (every box has at least one).
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    owner = np.arange(lo.shape[0])
    pieces = np.ones(lo.shape[0])
    force: dict[int, np.ndarray] = {}
    results_lo, results_hi, owners = [], [], []
    while owner.size:
        evaluation = _evaluate(tape, lo, hi, force)
        counts = (~np.isnan(evaluation.outcomes)).sum(axis=1)
        split = (evaluation.open_node != _NO_NODE) & (pieces * counts <= max_pieces) & \
            ~evaluation.empty
        done = ~split & ~evaluation.empty
        results_lo.append(evaluation.lo[done])
        results_hi.append(evaluation.hi[done])
        owners.append(owner[done])
        rows = np.flatnonzero(split)
        if rows.size == 0:
            break
        copies = np.repeat(rows, counts[rows])
        # the j-th copy of a row takes the row's j-th outcome
        index = np.arange(copies.size) - np.repeat(np.cumsum(counts[rows]) - counts[rows],
                                                   counts[rows])
        chosen = evaluation.outcomes[copies, index]
        nodes = evaluation.open_node[copies]
        force = {k: v[copies] for k, v in force.items()}
        for node in np.unique(nodes):
            column = force.setdefault(int(node), np.full(copies.size, np.nan))
            column[nodes == node] = chosen[nodes == node]
        lo, hi, owner = lo[copies], hi[copies], owner[copies]
        pieces = pieces[copies] * counts[copies]
    return np.concatenate(results_lo), np.concatenate(results_hi), np.concatenate(owners)
