"""Random declared systems, boxes and factors S over the whole expression grammar.

One generator, two sources of randomness: :func:`cases` is a hypothesis strategy (the tests:
derandomised, shrinkable) and :func:`random_case` draws the same distribution from a numpy
generator seeded by ``(seed, index)`` (the runner: every case reproducible on its own, so a
run can be chunked and resumed).

What is generated
-----------------
- 1-4 states, 1-2 inputs, ``next:`` dynamics (mostly ``x + c·E``, the shape of a discretised
  system, which keeps most of them Lipschitz with moderate constants) or ``rate:`` with
  ``eta`` and ``euler``/``rk4``; sometimes ``params``, ``definitions`` or an LQR stabiliser.
- Expressions ``E`` of depth <= 3 and a few nodes: sums (also differences of two terms of one
  kind, whose slopes may cancel), products, divisions, powers with
  constant and variable exponents, the smooth functions (mostly on arguments that keep them
  defined, sometimes raw: ``log(E)``, ``sqrt(E)``, ``asin(E)``, ``E / E``), kinks (``abs``,
  ``fmin``, ``fmax``, ``clip``), steps (``sign``, ``floor``, ``ceil``, ``wrap``, a comparison
  as a number) and branches (``a if c else b``, ``if_else`` with a comparison or any value as
  condition, ``and``/``or``/``not``, chained comparisons).
- State boxes with random centres (mostly within ±12, sometimes ±300) and log-uniform widths
  (down to 1e-3 of the scale, sometimes 1e-7, sometimes a single point), asymmetric about
  the centre; random input boxes (``u_max`` or ``input_box``);
  sometimes a well-conditioned S and a subset of the rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np
from hypothesis import strategies as st

__all__ = ["Case", "HypothesisSource", "RandomSource", "Source", "build_case", "cases",
           "random_case"]

T = TypeVar("T")


# --- randomness -----------------------------------------------------------------------------

class Source(Protocol):
    """Where the generator's choices come from."""

    def integer(self, low: int, high: int) -> int:
        """An integer in ``[low, high]``."""
        ...

    def uniform(self, low: float, high: float) -> float:
        """A float in ``[low, high]``."""
        ...

    def chance(self, probability: float) -> bool:
        """True with ``probability`` (shrinks to False)."""
        ...

    def weighted(self, options: Sequence[tuple[float, T]]) -> T:
        """One of ``(weight, option)`` pairs (shrinks to the first)."""
        ...


def _cumulative_pick(options: Sequence[tuple[float, T]], ticket: float) -> T:
    total = sum(w for w, _ in options)
    running = 0.0
    for weight, option in options:
        running += weight / total
        if ticket < running:
            return option
    return options[-1][1]


class HypothesisSource:
    """A :class:`Source` on hypothesis's ``draw`` (inside ``st.composite``).

    Parameters
    ----------
    draw : callable
        The ``draw`` of a composite strategy.
    """

    def __init__(self, draw: Callable[[st.SearchStrategy[Any]], Any]) -> None:
        self.draw = draw

    def integer(self, low: int, high: int) -> int:
        """An integer in ``[low, high]``."""
        return int(self.draw(st.integers(low, high)))

    def uniform(self, low: float, high: float) -> float:
        """A float in ``[low, high]``."""
        return float(self.draw(st.floats(low, high, allow_nan=False, allow_infinity=False)))

    def chance(self, probability: float) -> bool:
        """True with ``probability``: 0 (what hypothesis shrinks to) is False."""
        return self.draw(st.integers(0, 999)) >= round(1000 * (1 - probability))

    def weighted(self, options: Sequence[tuple[float, T]]) -> T:
        """One of the options by weight; ticket 0 (the shrink target) is the first."""
        return _cumulative_pick(options, self.draw(st.integers(0, 999)) / 1000)


class RandomSource:
    """A :class:`Source` on a numpy generator.

    Parameters
    ----------
    rng : numpy.random.Generator
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def integer(self, low: int, high: int) -> int:
        """An integer in ``[low, high]``."""
        return int(self.rng.integers(low, high + 1))

    def uniform(self, low: float, high: float) -> float:
        """A float in ``[low, high)``."""
        return float(self.rng.uniform(low, high))

    def chance(self, probability: float) -> bool:
        """True with ``probability``."""
        return bool(self.rng.random() < probability)

    def weighted(self, options: Sequence[tuple[float, T]]) -> T:
        """One of the options by weight."""
        return _cumulative_pick(options, float(self.rng.random()))


def _pick(source: Source, options: Sequence[T]) -> T:
    return options[source.integer(0, len(options) - 1)]


# --- expressions as text, with the precedence that decides the parentheses ------------------

_ATOM, _POW, _UNARY, _MUL, _ADD, _CMP, _NOT, _AND, _OR, _IF = 100, 90, 80, 70, 60, 50, 40, 30, \
    20, 10


@dataclass(frozen=True)
class _E:
    text: str
    prec: int
    var: bool = False  # whether a state or an input occurs (else CasADi folds it)


def _p(e: _E, need: int) -> str:
    return e.text if e.prec >= need else f"({e.text})"


def _num(c: float) -> _E:
    text = f"{abs(c):.6g}"
    return _E(f"-{text}", _UNARY) if c < 0 else _E(text, _ATOM)


def _name(name: str, var: bool = True) -> _E:
    return _E(name, _ATOM, var)


def _call(name: str, *args: _E) -> _E:
    return _E(f"{name}({', '.join(a.text for a in args)})", _ATOM, any(a.var for a in args))


def _add(a: _E, op: str, b: _E) -> _E:
    return _E(f"{_p(a, _ADD)} {op} {_p(b, _ADD + 1)}", _ADD, a.var or b.var)


def _mul(a: _E, op: str, b: _E) -> _E:
    return _E(f"{_p(a, _MUL)}{op}{_p(b, _MUL + 1)}", _MUL, a.var or b.var)


def _pow(a: _E, b: _E) -> _E:
    return _E(f"{_p(a, _ATOM)}**{_p(b, _UNARY)}", _POW, a.var or b.var)


def _cmp(a: _E, op: str, b: _E) -> _E:
    return _E(f"{_p(a, _CMP + 1)} {op} {_p(b, _CMP + 1)}", _CMP, a.var or b.var)


def _if(a: _E, condition: _E, b: _E) -> _E:
    return _E(f"{_p(a, _IF + 1)} if {_p(condition, _IF + 1)} else {_p(b, _IF)}", _IF,
              a.var or condition.var or b.var)


def _boolean(a: _E, op: str, b: _E) -> _E:
    prec = _AND if op == "and" else _OR
    return _E(f"{_p(a, prec)} {op} {_p(b, prec + 1)}", prec, a.var or b.var)


#: constants that make readable reproducers and reach the known hard cases
_NICE = (0.1, 0.5, 2.0, 1.0, 0.2, 0.05, 3.0, 10.0, 0.9, 0.3, 1.5, 0.999, 0.01, 4.0, 0.25)
_SCALES = (0.5, 0.1, 0.2, 2.0, -0.5, 0.05, 0.3, -1.0, 1.5)


class _Generator:
    """Expressions over one system's names, within a node budget."""

    def __init__(self, source: Source, states: Sequence[str], inputs: Sequence[str],
                 extras: Sequence[str]) -> None:
        self.s = source
        self.states, self.inputs, self.extras = list(states), list(inputs), list(extras)
        self.budget = 0
        self.own = self.states[0]

    # leaves and constants
    def constant(self, low: float = -3.0, high: float = 3.0) -> float:
        if self.s.chance(0.75):
            c = _pick(self.s, _NICE)
            return -c if self.s.chance(0.2) else c
        return round(self.s.uniform(low, high), 3)

    def positive(self) -> float:
        return self.s.weighted([(3, 1.0), (2, 0.5), (2, 2.0), (1, 1.5), (1, 0.1)])

    def scale(self) -> _E:
        return _num(_pick(self.s, _SCALES))

    def leaf(self) -> _E:
        options: list[tuple[float, Callable[[], _E]]] = [
            (3.0, lambda: _name(self.own)),
            (2.0, lambda: _name(_pick(self.s, self.states))),
            (2.0, lambda: _name(_pick(self.s, self.inputs))),
            (1.5, lambda: _num(self.constant())),
        ]
        if self.extras:
            options.append((1.0, lambda: _name(e := _pick(self.s, self.extras), e != "k")))
        options.append((0.1, lambda: _name("pi", var=False)))
        return self.s.weighted(options)()

    def variable(self) -> _E:
        return _name(_pick(self.s, [self.own, *self.states, *self.inputs]))

    # expressions
    def expr(self, depth: int) -> _E:
        if depth <= 0 or self.budget <= 0:
            return self.leaf()
        self.budget -= 1
        kind = self.s.weighted([
            (2.0, "leaf"), (3.0, "sum"), (2.0, "product"), (3.0, "smooth"), (1.0, "division"),
            (1.2, "power"), (0.7, "two"), (2.0, "kink"), (1.0, "step"), (1.2, "branch")])
        e: _E = getattr(self, f"_{kind}")(depth - 1)
        # a constant subtree is folded away by CasADi: spend the node on a variable instead
        return e if e.var or kind == "leaf" else self.variable()

    def _leaf(self, depth: int) -> _E:
        return self.leaf()

    def _sum(self, depth: int) -> _E:
        form = self.s.weighted([(2, "+"), (1.5, "-"), (1.5, "c"), (1.5, "pair")])
        if form == "pair":
            # two terms of one kind, subtracted: slopes that cancel (abs(x) - abs(x - c)),
            # and the dependency problem of interval arithmetic at its worst
            kind = self.s.weighted([(1, "smooth"), (2, "kink"), (1, "step"), (1, "power")])
            make = getattr(self, f"_{kind}")
            return _add(make(depth), "-", make(depth))
        a, b = self.expr(depth), self.expr(depth)
        if form == "c":
            return _add(_mul(self.scale(), "*", a), "+", b)
        return _add(a, form, b)

    def _product(self, depth: int) -> _E:
        if self.s.chance(0.5):
            return _mul(self.scale(), "*", self.expr(depth))
        return _mul(self.expr(depth), "*", self.expr(depth))

    def _smooth(self, depth: int) -> _E:
        name = self.s.weighted([(3, "sin"), (3, "cos"), (2, "tanh"), (2, "atan"), (1.5, "exp"),
                                (1, "sinh"), (1, "cosh"), (0.7, "tan"), (1, "log"),
                                (1, "sqrt"), (0.7, "asin"), (0.7, "acos")])
        a = self.expr(depth)
        raw = self.s.chance(0.15)  # outside the safe forms: undefined or unbounded parts
        if raw or name in ("sin", "cos", "tanh", "atan"):
            return _call(name, a)
        if name in ("exp", "sinh", "cosh", "tan"):
            return _call(name, _mul(_num(self.s.weighted([(2, 0.5), (1, -0.5), (1, 0.3),
                                                          (1, 1.0)])), "*", a))
        if name in ("log", "sqrt"):
            return _call(name, _add(_num(self.positive()), "+", _pow(a, _num(2))))
        inner = _call(_pick(self.s, ["tanh", "sin"]), a)
        return _call(name, _mul(_num(self.s.weighted([(1, 0.5), (1, 0.9)])), "*", inner))

    def _division(self, depth: int) -> _E:
        a, b = self.expr(depth), self.expr(depth)
        form = self.s.weighted([(3, "square"), (2, "cos"), (1, "raw"), (1, "offset")])
        if form == "square":
            return _mul(a, "/", _add(_num(self.positive()), "+", _pow(b, _num(2))))
        if form == "cos":
            return _mul(a, "/", _add(_num(self.s.weighted([(1, 1.5), (1, 2.0)])), "+",
                                     _call("cos", b)))
        if form == "raw":
            return _mul(a, "/", b)
        return _mul(a, "/", _add(b, "-", _num(self.constant())))

    def _power(self, depth: int) -> _E:
        if self.s.chance(0.3):
            # a variable exponent: exp(b log a), defined only where the base is positive
            if self.s.chance(0.5):
                base = _add(_num(self.positive()), "+", _pow(self.expr(depth), _num(2)))
            else:
                base = _add(self.variable(), "-", _num(self.constant()))
            return _pow(base, self.leaf())
        k = self.s.weighted([(3, 2.0), (2, 3.0), (1, -1.0), (1, 0.5), (1, 1.5), (1, 2.5),
                             (0.5, -2.0)])
        a = self.expr(depth)
        if k == round(k) and k > 0:
            return _pow(a, _num(k))
        form = self.s.weighted([(3, "safe"), (1, "raw"), (1, "offset")])
        if form == "safe":
            a = _add(_num(self.positive()), "+", _pow(a, _num(2)))
        elif form == "offset":
            a = _add(a, "-", _num(self.constant()))
        return _pow(a, _num(k))

    def _two(self, depth: int) -> _E:
        a, b = self.expr(depth), self.expr(depth)
        form = self.s.weighted([(1, "atan2"), (1, "atan2_right"), (1, "hypot")])
        if form == "atan2":
            return _call("atan2", a, b)
        if form == "atan2_right":
            return _call("atan2", a, _add(_num(self.positive()), "+", _pow(b, _num(2))))
        return _call("hypot", a, b)

    def _kink(self, depth: int) -> _E:
        a = self.expr(depth)
        form = self.s.weighted([(2, "abs"), (1.5, "abs_offset"), (1, "fmin"), (1, "fmax"),
                                (1, "fmin_c"), (1, "fmax_c"), (2, "clip")])
        if form == "abs":
            return _call("abs", a)
        if form == "abs_offset":
            return _call("abs", _add(a, "-", _num(self.constant())))
        if form in ("fmin", "fmax"):
            return _call(form, a, self.expr(depth))
        if form in ("fmin_c", "fmax_c"):
            return _call(form[:4], a, _num(self.constant()))
        lo = self.s.weighted([(2, -1.0), (1, -0.5), (1, 0.0), (1, self.constant())])
        width = self.s.weighted([(2, 2.0), (1, 1.0), (1, 0.5), (1, 0.1)])
        return _call("clip", a, _num(lo), _num(round(lo + width, 6)))

    def _step(self, depth: int) -> _E:
        a = self.expr(depth)
        form = self.s.weighted([(1, "sign"), (1.5, "floor"), (1, "floor_c"), (1, "ceil"),
                                (1.5, "wrap"), (1, "compare")])
        if form == "sign":
            return _mul(_call("sign", a), "*", self.expr(depth))
        if form == "floor":
            divisor = self.s.weighted([(2, 10.0), (1, 2.0), (1, 1.0), (1, 0.5)])
            return _call("floor", _mul(a, "/", _num(divisor)))
        if form == "floor_c":
            return _call("floor", _mul(self.scale(), "*", a))
        if form == "ceil":
            return _call("ceil", a)
        if form == "wrap":
            return _call("wrap", a)
        return _mul(self.scale(), "*", self.comparison(depth))

    def _branch(self, depth: int) -> _E:
        a, b = self.expr(depth), self.expr(depth)
        form = self.s.weighted([(2, "ifexp"), (1, "continuous"), (2, "if_else"),
                                (1.5, "if_else_value")])
        if form == "ifexp":
            return _if(a, self.condition(depth), b)
        if form == "continuous":
            # the larger of the two: continuous, though the comparison is undecided on a box
            return _if(a, _cmp(a, ">", b), b)
        if form == "if_else":
            return _call("if_else", self.condition(depth), a, b)
        return _call("if_else", self.value_condition(depth), a, b)

    # conditions
    def comparison(self, depth: int) -> _E:
        a = self.expr(depth)
        form = self.s.weighted([(2, "<"), (1, "<="), (1, ">"), (1, ">="), (1, "chain")])
        if form == "chain":
            lo = self.constant()
            return _E(f"{_p(_num(lo), _CMP + 1)} < {_p(a, _CMP + 1)} < "
                      f"{_p(_num(round(lo + self.positive(), 6)), _CMP + 1)}", _CMP, a.var)
        b = self.expr(depth) if self.s.chance(0.5) else _num(self.constant())
        return _cmp(a, form, b)

    def value_condition(self, depth: int) -> _E:
        """A condition that is a number: true where nonzero."""
        a = self.expr(depth)
        form = self.s.weighted([(2, "bump"), (1, "plain"), (1, "fmin")])
        if form == "bump":
            # fmax(c - |a|, 0): nonzero on a band, exactly 0 outside it
            return _call("fmax", _add(_num(self.s.weighted([(1, 0.5), (1, 1.0), (1, 0.2)])),
                                      "-", _call("abs", a)), _num(0))
        if form == "fmin":
            return _call("fmin", a, _num(0))
        return a

    def condition(self, depth: int) -> _E:
        form = self.s.weighted([(3, "compare"), (1, "value"), (1.5, "boolean")])
        if form == "compare" or (form == "boolean" and depth <= 0):
            return self.comparison(depth)
        if form == "value":
            return self.value_condition(depth)
        op = self.s.weighted([(1, "and"), (1, "or"), (1, "not")])
        if op == "not":
            a = self.condition(depth - 1)
            return _E(f"not {_p(a, _NOT)}", _NOT, a.var)
        return _boolean(self.condition(depth - 1), op, self.condition(depth - 1))


# --- cases ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One falsification attempt: a declaration, a state box, optionally S and rows.

    Attributes
    ----------
    declaration : dict
        The plain-data declaration of the system (what :class:`DeclaredSystem` takes).
    low, high : tuple of float
        The state box.
    factor : tuple of tuples, optional
        S (k × k, k the number of rows): the certificate bounds ``‖S J S⁻¹‖₂``.
    rows : tuple of int, optional
        The states whose principal block of J is bounded (all when None).
    """

    declaration: dict[str, Any]
    low: tuple[float, ...]
    high: tuple[float, ...]
    factor: tuple[tuple[float, ...], ...] | None = None
    rows: tuple[int, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        """The case as plain JSON data (what :meth:`from_json` reads back)."""
        return {"declaration": self.declaration, "low": list(self.low), "high": list(self.high),
                "factor": None if self.factor is None else [list(r) for r in self.factor],
                "rows": None if self.rows is None else list(self.rows)}

    @classmethod
    def from_json(cls, raw: dict[str, Any]) -> Case:
        """The case :meth:`to_json` wrote."""
        factor = raw.get("factor")
        rows = raw.get("rows")
        return cls(declaration=raw["declaration"], low=tuple(raw["low"]),
                   high=tuple(raw["high"]),
                   factor=None if factor is None else tuple(tuple(r) for r in factor),
                   rows=None if rows is None else tuple(rows))

    def factor_array(self) -> np.ndarray | None:
        """S as an array (None: the identity)."""
        return None if self.factor is None else np.array(self.factor, dtype=float)


def _box(source: Source, n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    low, high = [], []
    for _ in range(n):
        scale = source.weighted([(6, 1.0), (2.5, 3.0), (1.5, 12.0), (0.3, 300.0)])
        centre = 0.0 if source.chance(0.2) else round(source.uniform(-scale, scale), 3)
        if source.chance(0.03):  # a point: the coordinate fixed
            low.append(centre)
            high.append(centre)
            continue
        if source.chance(0.08):  # very narrow, down to 1e-7 of the scale
            width = scale * 10 ** source.uniform(-7.0, -3.0)
        else:
            width = 10 ** source.uniform(-2.5, math.log10(2 * scale))
        share = 0.5 if source.chance(0.4) else source.uniform(0.05, 0.95)  # asymmetric
        lo = float(f"{centre - share * width:.9g}")
        hi = float(f"{lo + width:.9g}")
        if hi <= lo:
            hi = float(np.nextafter(lo, np.inf)) + abs(lo) * 1e-9 + 1e-12
        low.append(lo)
        high.append(hi)
    return tuple(low), tuple(high)


def _input_box(source: Source, p: int) -> dict[str, Any]:
    if source.chance(0.4):
        return {"u_max": source.weighted([(2, 0.1), (2, 0.5), (1, 1.0), (1, 2.0), (1, 0.01)])}
    low, high = [], []
    for _ in range(p):
        centre = source.weighted([(3, 0.0), (1, 0.5), (1, 1.0), (1, 2.0), (1, -1.0),
                                  (1, round(source.uniform(-2, 2), 2))])
        width = float(f"{10 ** source.uniform(-3.0, 0.5):.3g}")
        share = 0.5 if source.chance(0.5) else source.uniform(0.1, 0.9)
        lo = float(f"{centre - share * width:.6g}")
        hi = float(f"{lo + width:.6g}")
        low.append(lo)
        high.append(hi if hi > lo else lo + 1e-3)
    return {"input_box": {"low": low, "high": high}}


def _factor(source: Source, k: int) -> tuple[tuple[float, ...], ...]:
    form = source.weighted([(1, "diagonal"), (1, "dense"), (1, "triangular")])
    diagonal = [round(source.uniform(0.5, 2.0), 3) for _ in range(k)]
    S = np.diag(diagonal)
    if form == "dense":
        S = np.eye(k) + np.array([[round(source.uniform(-0.3, 0.3), 3) for _ in range(k)]
                                  for _ in range(k)])
    elif form == "triangular":
        for i in range(k):
            for j in range(i):
                S[i, j] = round(source.uniform(-0.5, 0.5), 3)
    if np.linalg.cond(S) > 20:  # well conditioned: the norms' rounding stays negligible
        S = np.diag(diagonal)
    return tuple(tuple(float(v) for v in row) for row in S)


def _stabilised(declaration: dict[str, Any], texts: list[str]) -> dict[str, Any] | None:
    """The declaration with an LQR stabiliser and offsets making the goal an equilibrium."""
    from tests.falsification.evaluator import Model  # the generator needs f at the goal

    probe = dict(declaration, next=dict(zip(declaration["states"], texts, strict=True)))
    value = Model(probe).value(declaration["goal"], [0.0] * len(declaration["inputs"]))
    if value is None:
        return None
    shifted = {}
    n, p = len(declaration["states"]), len(declaration["inputs"])
    for i, (state, text, v, g) in enumerate(zip(declaration["states"], texts, value,
                                                declaration["goal"], strict=True)):
        offset = float(v - g)
        # an input in every state's equation, so that the LQR usually has something to steer
        text = f"({text}) + 0.1*{declaration['inputs'][i % p]}"
        shifted[state] = text if offset == 0 else (
            f"{text} - {offset!r}" if offset > 0 else f"{text} + {-offset!r}")
    return dict(declaration, next=shifted, stabiliser={"kind": "lqr", "q": [1.0] * n,
                                                       "r": [1.0] * p})


def build_case(source: Source) -> Case:
    """Draw one :class:`Case` from ``source`` (the generator of this module).

    Parameters
    ----------
    source : Source

    Returns
    -------
    Case
    """
    n = source.weighted([(3.5, 1), (3.5, 2), (1.8, 3), (1.2, 4)])
    p = source.weighted([(7, 1), (3, 2)])
    if source.chance(0.2):
        states = ["p", "v", "theta", "w"][:n]
    else:
        states = [f"x{i + 1}" for i in range(n)]
    inputs = [f"u{i + 1}" for i in range(p)]
    declaration: dict[str, Any] = {"name": "fz", "states": states, "inputs": inputs}
    extras: list[str] = []
    gen = _Generator(source, states, inputs, extras)
    if source.chance(0.1):
        declaration["params"] = {"k": gen.constant()}
        extras.append("k")
    if source.chance(0.1):
        gen.budget = 3
        declaration["definitions"] = {"d": gen.expr(2).text}
        extras.append("d")
    continuous = source.chance(0.25)
    integrator = "rk4" if continuous and n <= 2 and source.chance(0.3) else "euler"
    budget = {1: 8, 2: 6, 3: 4, 4: 3}[n] // (2 if integrator == "rk4" else 1)
    texts = []
    for state in states:
        gen.own, gen.budget = state, budget
        e = gen.expr(source.weighted([(1, 1), (3, 2), (3, 3)]))
        if continuous:
            if source.chance(0.4):
                e = _add(_mul(_num(-_pick(source, (0.5, 1.0, 2.0))), "*", _name(state)), "+", e)
        else:
            form = source.weighted([(3, "increment"), (2, "scaled"), (1.5, "plain")])
            if form == "increment":
                e = _add(_name(state), "+", _mul(_num(_pick(source, (0.1, 0.05, 0.2, 0.5))),
                                                 "*", e))
            elif form == "scaled":
                e = _add(_mul(_num(_pick(source, (0.9, 0.5, 1.0, -0.5))), "*", _name(state)),
                         "+", e)
        texts.append(e.text)
    declaration.update(_input_box(source, p))
    low, high = _box(source, n)
    declaration["goal"] = [float(f"{(lo + hi) / 2:.6g}") for lo, hi in zip(low, high,
                                                                          strict=True)]
    if continuous:
        declaration["rate"] = dict(zip(states, texts, strict=True))
        declaration["eta"] = _pick(source, (0.1, 0.05, 0.2))
        declaration["integrator"] = integrator
    elif n <= 3 and source.chance(0.05):
        declaration = _stabilised(declaration, texts) or dict(
            declaration, next=dict(zip(states, texts, strict=True)))
    else:
        declaration["next"] = dict(zip(states, texts, strict=True))
    rows = None
    if n >= 2 and source.chance(0.1):
        chosen = sorted({source.integer(0, n - 1) for _ in range(source.integer(1, n - 1))})
        rows = tuple(chosen)
    factor = _factor(source, n if rows is None else len(rows)) if source.chance(0.3) else None
    return Case(declaration=declaration, low=low, high=high, factor=factor, rows=rows)


@st.composite
def cases(draw: Callable[[st.SearchStrategy[Any]], Any]) -> Case:
    """The hypothesis strategy of :class:`Case` (:func:`build_case` on ``draw``)."""
    return build_case(HypothesisSource(draw))


def random_case(seed: int, index: int) -> Case:
    """Case ``index`` of the run seeded ``seed`` (independent of every other index).

    Parameters
    ----------
    seed, index : int

    Returns
    -------
    Case
    """
    return build_case(RandomSource(np.random.default_rng([seed, index])))
