"""The declared dynamics at 60 digits: an evaluator independent of CasADi and of the tapes.

A declaration (the plain dict a :class:`~pipeline.systems.DeclaredSystem` is built from) is
parsed here with :mod:`ast` and interpreted in :mod:`mpmath`, mirroring the grammar of
``pipeline/systems/declared/expressions.py``: numbers, names, ``+ - * / **``, unary ``-``,
comparisons, ``and``/``or``/``not``, ``a if c else b`` and the whitelisted functions, plus
``params``, ``definitions``, ``rate`` with ``euler``/``rk4`` and the LQR stabiliser.

Two details make the values comparable with the enclosures of the tapes, ulp for ulp:

- Constant subexpressions are folded in double precision, as CasADi folds them when it builds
  the expression (``0.1*0.3*x`` has the constant ``0.30000000000000004/10``, not ``0.03``).
  Everything that depends on a state or an input is evaluated at 60 digits.
- Every operation where ``f`` or ``∂f/∂x`` may switch (``abs``, ``fmin``, a comparison, a
  truth test, ``floor``, the branch cut of ``atan2``, ``sqrt`` at 0, a pole of ``tan``...)
  appends a token to a *signature*. Where the signatures at ``x`` and at ``x ± δ e_j`` agree,
  ``f`` is one smooth branch around ``x`` and its Jacobian is the central difference at a
  step far below ``δ``; elsewhere :meth:`Model.jacobian` returns None (J is not defined, or
  the point is within ``δ`` of a switch).

Values that are compared with enclosures (f, J, differences of f) are computed at 60 digits
and again at more, until two levels agree to 20 digits: an intermediate ``1e56`` would
otherwise eat the digits of a difference or a small result.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mpmath
import numpy as np

__all__ = ["DIGITS", "Model", "Undefined", "mpf", "to_float"]

#: working precision of the evaluator, in decimal digits
DIGITS = 60

# a private context: the global mpmath.mp is left alone
_ctx = mpmath.MPContext()
_ctx.dps = DIGITS
_mpf = _ctx.mpf
_PI = _ctx.pi  # the exact π, where a *switch* lies (tan's poles); constants use math.pi
_ZERO, _ONE = _mpf(0), _mpf(1)

Env = dict[str, Any]
Signature = list[object]
Node = Callable[[Env, Signature], Any]
#: a compiled subexpression: a float (a constant, folded in double precision) or a node
Compiled = float | Node


class Undefined(ArithmeticError):
    """The expression has no real value at the point (a domain error, a division by 0)."""


def _cmp(a: Any, b: Any) -> int:
    return (a > b) - (a < b)


def _truth(value: Any, signature: Signature) -> bool:
    signature.append(("truth", value != 0, _cmp(value, 0)))
    return bool(value != 0)


def _as_node(item: Compiled) -> Node:
    if isinstance(item, float):
        constant = _mpf(item)
        return lambda env, signature: constant
    return item


def _float_op(function: Callable[..., float], *args: float) -> float:
    """A constant folded as CasADi folds it (C doubles); NaN where the double has no value."""
    try:
        with np.errstate(all="ignore"):
            return float(function(*args))
    except (ValueError, ZeroDivisionError, OverflowError):
        return math.nan


#: the largest magnitude of any intermediate value since the last reset (what the precision
#: of a difference must exceed: 1e91 + v loses v's perturbations at 60 digits)
_MAGNITUDE = [_ZERO]
#: about the largest double
_HUGE = _mpf(1.7e308)


def _tracked(item: Compiled) -> Compiled:
    """The node, recording the magnitude of every value it produces."""
    if isinstance(item, float) or getattr(item, "tracked", False):
        return item
    node = item

    def tracked(env: Env, signature: Signature) -> Any:
        value = node(env, signature)
        magnitude = abs(value)
        if magnitude > _MAGNITUDE[0]:
            _MAGNITUDE[0] = magnitude
        return value

    tracked.tracked = True  # type: ignore[attr-defined]
    return tracked


def _extra_digits(evaluate: Callable[[], Any]) -> int:
    """Digits beyond the levels' own that ``evaluate``'s largest intermediate value needs."""
    _MAGNITUDE[0] = _ZERO
    evaluate()
    magnitude = _MAGNITUDE[0]
    if not magnitude <= _HUGE:
        # past the doubles' range CasADi's value is ±inf or NaN: nothing to compare with
        # (and e^(1e65) would need 1e65 digits)
        raise Undefined("an intermediate value beyond the range of doubles")
    return max(0, int(_ctx.ceil(_ctx.log10(magnitude)))) if magnitude > 1 else 0


def _check(value: Any) -> Any:
    if not _ctx.isfinite(value):
        raise Undefined("not finite")
    return value


# --- operations on 60-digit values: (value, tokens) --------------------------------------------

def _div(a: Any, b: Any, signature: Signature) -> Any:
    if b == 0:
        raise Undefined("division by 0")
    signature.append(("div", _cmp(b, 0)))
    return a / b


def _pow_constant(a: Any, c: float, signature: Signature) -> Any:
    if c == round(c) and abs(c) < 2**53:
        k = int(c)
        if k < 0:
            if a == 0:
                raise Undefined("a negative power of 0")
            signature.append(("pole", _cmp(a, 0)))
        return a**k
    if a < 0:
        raise Undefined("a fractional power of a negative number")
    if a == 0:
        if c < 0:
            raise Undefined("a negative power of 0")
        signature.append(("pow0", True))
        return _ZERO
    signature.append(("pow0", False))
    return _ctx.power(a, _mpf(c))


def _pow_general(a: Any, b: Any, signature: Signature) -> Any:
    # C's pow is real for a < 0 and an integer b, but ∂/∂b (log a) is not: skipped as undefined
    if a <= 0:
        raise Undefined("a variable power of a non-positive number")
    return _ctx.power(a, b)


def _sqrt(a: Any, signature: Signature) -> Any:
    if a < 0:
        raise Undefined("sqrt of a negative number")
    signature.append(("sqrt0", a == 0))
    return _ctx.sqrt(a)


def _log(a: Any, signature: Signature) -> Any:
    if a <= 0:
        raise Undefined("log of a non-positive number")
    return _ctx.log(a)


def _arc(function: Callable[[Any], Any]) -> Callable[[Any, Signature], Any]:
    def apply(a: Any, signature: Signature) -> Any:
        if abs(a) > 1:
            raise Undefined("asin/acos outside [-1, 1]")
        signature.append(("arc", a == 1, a == -1))
        return function(a)
    return apply


def _tan(a: Any, signature: Signature) -> Any:
    signature.append(("tan", _ctx.floor((a - _PI / 2) / _PI)))
    return _ctx.tan(a)


def _abs(a: Any, signature: Signature) -> Any:
    signature.append(("abs", _cmp(a, 0)))
    return abs(a)


def _sign(a: Any, signature: Signature) -> Any:
    signature.append(("sign", _cmp(a, 0)))
    return _mpf(_cmp(a, 0))


def _floor(a: Any, signature: Signature) -> Any:
    value = _ctx.floor(a)
    signature.append(("floor", value))
    return value


def _ceil(a: Any, signature: Signature) -> Any:
    value = _ctx.ceil(a)
    signature.append(("ceil", value))
    return value


def _fmin(a: Any, b: Any, signature: Signature) -> Any:
    signature.append(("fmin", _cmp(a, b)))
    return a if a <= b else b


def _fmax(a: Any, b: Any, signature: Signature) -> Any:
    signature.append(("fmax", _cmp(a, b)))
    return a if a >= b else b


def _atan2(y: Any, x: Any, signature: Signature) -> Any:
    if x == 0 and y == 0:
        raise Undefined("atan2(0, 0)")
    # the branch cut: the negative x axis (the angle jumps by 2π across it)
    signature.append(("atan2", _cmp(y, 0) if x < 0 else 2))
    return _ctx.atan2(y, x)


_SMOOTH: dict[str, Callable[[Any], Any]] = {
    "sin": _ctx.sin, "cos": _ctx.cos, "atan": _ctx.atan, "sinh": _ctx.sinh,
    "cosh": _ctx.cosh, "tanh": _ctx.tanh, "exp": _ctx.exp}
_UNARY: dict[str, Callable[[Any, Signature], Any]] = {
    "tan": _tan, "asin": _arc(_ctx.asin), "acos": _arc(_ctx.acos), "log": _log,
    "sqrt": _sqrt, "abs": _abs, "sign": _sign, "floor": _floor, "ceil": _ceil}
_BINARY_FUNCTIONS: dict[str, Callable[[Any, Any, Signature], Any]] = {
    "atan2": _atan2, "fmin": _fmin, "fmax": _fmax}

# the same functions on doubles, for folded constants (CasADi calls the C library)
_FLOAT_UNARY: dict[str, Callable[[float], float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
    "atan": math.atan, "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh,
    "exp": math.exp, "log": math.log, "sqrt": math.sqrt, "abs": abs,
    "sign": lambda a: float((a > 0) - (a < 0)), "floor": math.floor, "ceil": math.ceil}
_FLOAT_BINARY: dict[str, Callable[[float, float], float]] = {
    "atan2": math.atan2, "fmin": min, "fmax": max}
_FLOAT_ARITHMETIC: dict[type[ast.AST], Callable[[float, float], float]] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b, ast.Pow: math.pow}
_COMPARISONS: dict[type[ast.AST], Callable[[Any, Any], bool]] = {
    ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b}


class _Compiler:
    """Declared text -> :data:`Compiled` (a float or a closure), names resolved by scope."""

    def __init__(self, constants: Mapping[str, float], variables: set[str]) -> None:
        self.constants = dict(constants)
        self.variables = set(variables)

    def compile(self, text: Any) -> Compiled:
        return self._visit(ast.parse(str(text).strip(), mode="eval").body)

    def _visit(self, node: ast.AST) -> Compiled:
        return _tracked(self._dispatch(node))

    def _dispatch(self, node: ast.AST) -> Compiled:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in self.variables:
                name = node.id
                return lambda env, signature: env[name]
            if node.id in self.constants:
                return float(self.constants[node.id])
            raise ValueError(f"unknown name {node.id!r}")
        if isinstance(node, ast.UnaryOp):
            operand = self._visit(node.operand)
            if isinstance(node.op, ast.UAdd):
                return operand
            if isinstance(node.op, ast.USub):
                if isinstance(operand, float):
                    return -operand
                return lambda env, signature: -operand(env, signature)
            if isinstance(node.op, ast.Not):
                return self._not(operand)
        if isinstance(node, ast.BinOp):
            return self._binary(type(node.op), self._visit(node.left), self._visit(node.right))
        if isinstance(node, ast.Compare):
            return self._compare(node)
        if isinstance(node, ast.BoolOp):
            return self._boolean(isinstance(node.op, ast.And),
                                 [self._visit(v) for v in node.values])
        if isinstance(node, ast.IfExp):
            return self._if_else(self._visit(node.test), self._visit(node.body),
                                 self._visit(node.orelse))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            return self._call(node.func.id, [self._visit(a) for a in node.args])
        raise ValueError(f"{type(node).__name__} is outside the grammar")

    # --- pieces -------------------------------------------------------------------------------

    def _binary(self, op: type[ast.AST], left: Compiled, right: Compiled) -> Compiled:
        return _tracked(self._arithmetic(op, left, right))

    def _arithmetic(self, op: type[ast.AST], left: Compiled, right: Compiled) -> Compiled:
        if isinstance(left, float) and isinstance(right, float):
            return _float_op(_FLOAT_ARITHMETIC[op], left, right)
        a, b = _as_node(left), _as_node(right)
        if op is ast.Add:
            return lambda env, s: a(env, s) + b(env, s)
        if op is ast.Sub:
            return lambda env, s: a(env, s) - b(env, s)
        if op is ast.Mult:
            return lambda env, s: a(env, s) * b(env, s)
        if op is ast.Div:
            return lambda env, s: _div(a(env, s), b(env, s), s)
        if op is ast.Pow:
            if isinstance(right, float):
                c = right
                return lambda env, s: _pow_constant(a(env, s), c, s)
            return lambda env, s: _pow_general(a(env, s), b(env, s), s)
        raise ValueError(f"the operator {op.__name__} is outside the grammar")

    def _not(self, operand: Compiled) -> Compiled:
        if isinstance(operand, float):
            return float(operand == 0)
        a = operand
        return lambda env, s: _ONE if not _truth(a(env, s), s) else _ZERO

    def _compare(self, node: ast.Compare) -> Compiled:
        operands = [self._visit(node.left), *(self._visit(c) for c in node.comparators)]
        if all(isinstance(o, float) for o in operands):
            return float(all(_COMPARISONS[type(op)](a, b) for op, a, b in
                             zip(node.ops, operands, operands[1:], strict=False)))
        nodes = [_as_node(o) for o in operands]
        tests = [_COMPARISONS[type(op)] for op in node.ops]

        def compare(env: Env, s: Signature) -> Any:
            # CasADi evaluates every operand and ands the terms (no short circuit)
            values = [n(env, s) for n in nodes]
            result = True
            for test, a, b in zip(tests, values, values[1:], strict=False):
                s.append(("cmp", _cmp(a, b)))
                result = result and test(a, b)
            return _ONE if result else _ZERO

        return compare

    def _boolean(self, conjunction: bool, values: list[Compiled]) -> Compiled:
        nodes = [_as_node(v) for v in values]

        def combine(env: Env, s: Signature) -> Any:
            truths = [_truth(n(env, s), s) for n in nodes]  # every operand, as CasADi
            result = all(truths) if conjunction else any(truths)
            return _ONE if result else _ZERO

        return combine

    def _if_else(self, test: Compiled, body: Compiled, orelse: Compiled) -> Compiled:
        if isinstance(test, float):
            return body if test != 0 else orelse
        condition, yes, no = test, _as_node(body), _as_node(orelse)
        # CasADi evaluates both branches but masks the other one's value (if_else_zero):
        # only the selected branch can make the value undefined
        return lambda env, s: yes(env, s) if _truth(condition(env, s), s) else no(env, s)

    def _call(self, name: str, args: list[Compiled]) -> Compiled:
        return _tracked(self._function(name, args))

    def _function(self, name: str, args: list[Compiled]) -> Compiled:
        if name == "hypot":
            a, b = args
            return self._call("sqrt", [self._binary(ast.Add, self._binary(ast.Mult, a, a),
                                                    self._binary(ast.Mult, b, b))])
        if name == "clip":
            a, lo, hi = args
            return self._call("fmin", [self._call("fmax", [a, lo]), hi])
        if name == "wrap":
            # π - (b - 2π floor(b / 2π)), b = π - a, with the double constants of expressions.py
            b = self._binary(ast.Sub, math.pi, args[0])
            turns = self._call("floor", [self._binary(ast.Div, b, 2.0 * math.pi)])
            return self._binary(ast.Sub, math.pi, self._binary(
                ast.Sub, b, self._binary(ast.Mult, 2.0 * math.pi, turns)))
        if name == "if_else":
            return self._if_else(*args)
        if all(isinstance(a, float) for a in args):
            table = _FLOAT_UNARY if len(args) == 1 else _FLOAT_BINARY
            return _float_op(table[name], *args)  # type: ignore[arg-type]
        nodes = [_as_node(a) for a in args]
        if name in _SMOOTH:
            smooth, (a,) = _SMOOTH[name], nodes
            return lambda env, s: smooth(a(env, s))
        if name in _UNARY:
            unary, (a,) = _UNARY[name], nodes
            return lambda env, s: unary(a(env, s), s)
        if name in _BINARY_FUNCTIONS:
            binary, (a, b) = _BINARY_FUNCTIONS[name], nodes
            return lambda env, s: binary(a(env, s), b(env, s), s)
        raise ValueError(f"unknown function {name!r}")


def _per_state(raw: Any, states: Sequence[str]) -> list[Any]:
    if isinstance(raw, Mapping):
        return [raw[s] for s in states]
    return list(raw)


class Model:
    """The successor ``f(x, u)`` of a declaration, at :data:`DIGITS` digits.

    Parameters
    ----------
    declaration : mapping
        The declaration dict (``states``, ``inputs``, ``next`` or ``rate`` with ``eta`` and
        ``integrator``, optional ``params``, ``definitions`` and ``goal``).
    gain : (p, n) array, optional
        The LQR gain K of ``stabiliser: {kind: lqr}`` (the system's ``gain``): the successor
        is then ``f(x, u - K (x - goal))``, as the declared system's.
    """

    def __init__(self, declaration: Mapping[str, Any], gain: np.ndarray | None = None) -> None:
        self.states = tuple(declaration["states"])
        self.inputs = tuple(declaration["inputs"])
        self.n, self.p = len(self.states), len(self.inputs)
        constants: dict[str, float] = {"pi": math.pi}
        constants.update({k: float(v) for k, v in (declaration.get("params") or {}).items()})
        self.continuous = "rate" in declaration
        self.eta = float(declaration["eta"]) if declaration.get("eta") is not None else None
        if self.eta is not None:
            constants["eta"] = self.eta
        self.integrator = declaration.get("integrator", "euler")
        compiler = _Compiler(constants, {*self.states, *self.inputs})
        self.definitions: list[tuple[str, Node]] = []
        for name, text in (declaration.get("definitions") or {}).items():
            compiled = compiler.compile(text)
            if isinstance(compiled, float):
                compiler.constants[name] = compiled
            else:
                self.definitions.append((name, compiled))
                compiler.variables.add(name)
        texts = _per_state(declaration["rate" if self.continuous else "next"], self.states)
        self.expressions = [_as_node(compiler.compile(t)) for t in texts]
        goal = declaration.get("goal")
        self.goal = [_mpf(float(g)) for g in (goal if goal is not None else [0.0] * self.n)]
        self.gain = None if gain is None else [[_mpf(float(k)) for k in row]
                                               for row in np.asarray(gain, dtype=float)]

    # --- evaluation -----------------------------------------------------------------------------

    def _dynamics(self, x: Sequence[Any], v: Sequence[Any], signature: Signature) -> list[Any]:
        env: Env = dict(zip(self.states, x, strict=True))
        env.update(zip(self.inputs, v, strict=True))
        for name, node in self.definitions:
            env[name] = node(env, signature)
        values = [_check(e(env, signature)) for e in self.expressions]
        for value in values:  # the integrator's sums are outside the compiled nodes
            _MAGNITUDE[0] = max(_MAGNITUDE[0], abs(value))
        return values

    def successor(self, x: Sequence[Any], u: Sequence[Any]) -> tuple[list[Any], tuple[object, ...]]:
        """``f(x, u)`` and its signature (the branch taken at every switching operation).

        Parameters
        ----------
        x, u : sequences of floats or mpf

        Returns
        -------
        values : list of mpf
        signature : tuple

        Raises
        ------
        Undefined
            Where ``f`` has no real value (the declared system gives NaN or ±inf there).
        """
        x = [_mpf(v) for v in x]
        v = [_mpf(w) for w in u]
        signature: Signature = []
        if self.gain is not None:
            # u - K (x - goal): the LQR's correction, as declaration.py substitutes it
            d = [xi - gi for xi, gi in zip(x, self.goal, strict=True)]
            v = [vi - _ctx.fsum(k * di for k, di in zip(row, d, strict=True))
                 for vi, row in zip(v, self.gain, strict=True)]
        if not self.continuous:
            return self._dynamics(x, v, signature), tuple(signature)
        assert self.eta is not None
        eta = self.eta
        k1 = self._dynamics(x, v, signature)
        if self.integrator == "euler":
            return [xi + _mpf(eta) * ki for xi, ki in zip(x, k1, strict=True)], tuple(signature)
        half = _mpf(eta / 2)  # the double eta / 2, as _integrate computes it
        k2 = self._dynamics([xi + half * ki for xi, ki in zip(x, k1, strict=True)], v, signature)
        k3 = self._dynamics([xi + half * ki for xi, ki in zip(x, k2, strict=True)], v, signature)
        k4 = self._dynamics([xi + _mpf(eta) * ki for xi, ki in zip(x, k3, strict=True)], v,
                            signature)
        sixth = _mpf(eta / 6)
        return ([xi + sixth * (a + 2 * b + 2 * c + d)
                 for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)], tuple(signature))

    def precise(self, x: Sequence[float], u: Sequence[float]) -> list[Any] | None:
        """``f(x, u)`` to 20 significant digits whatever the cancellation inside it: evaluated
        at increasing precision until two levels agree (None where undefined or unresolved).

        Parameters
        ----------
        x, u : sequences of floats

        Returns
        -------
        list of mpf or None
        """
        try:
            extra = _extra_digits(lambda: self.successor(x, u))
            return _converged(lambda step: self.successor(x, u)[0], extra)
        except Undefined:
            return None

    def value(self, x: Sequence[float], u: Sequence[float]) -> np.ndarray | None:
        """``f(x, u)`` rounded to doubles, or None where it is undefined (or unresolved).

        Parameters
        ----------
        x, u : sequences of floats

        Returns
        -------
        (n,) array or None
        """
        values = self.precise(x, u)
        return None if values is None else np.array([float(v) for v in values])

    def difference(self, x: Sequence[float], y: Sequence[float], u: Sequence[float]
                   ) -> list[Any] | None:
        """``f(x, u) - f(y, u)`` to 20 significant digits (None where undefined/unresolved).

        Parameters
        ----------
        x, y, u : sequences of floats

        Returns
        -------
        list of mpf or None
        """
        def compute(step: float) -> list[Any]:
            a, b = self.successor(x, u)[0], self.successor(y, u)[0]
            return [p - q for p, q in zip(a, b, strict=True)]

        try:
            extra = max(_extra_digits(lambda: self.successor(x, u)),
                        _extra_digits(lambda: self.successor(y, u)))
            return _converged(compute, extra)
        except Undefined:
            return None

    def jacobian(self, x: Sequence[float], u: Sequence[float], *, delta: float = 1e-12
                 ) -> list[list[Any]] | None:
        """``∂f/∂x`` where ``f`` is one smooth branch around ``x``, else None.

        Central differences at a step far below ``delta``, at increasing precision (60 digits
        and a step of 1e-25, then more digits and smaller steps) until two levels agree to 20
        digits, every level with as many more digits as the largest intermediate value has:
        ``v + cosh(212)`` (1e91) would otherwise absorb the step in v, at every level alike.

        Parameters
        ----------
        x, u : sequences of floats
        delta : float
            ``f`` must take the same branch at ``x ± delta·max(1, |x_j|) e_j`` for every j
            (no switch within that distance along the axes): J is not defined on a switch.

        Returns
        -------
        (n, n) nested list of mpf, or None
        """
        try:
            _, signature = self.successor(x, u)
            extra = _extra_digits(lambda: self.successor(x, u))
            centre = [_mpf(v) for v in x]
            scales = [max(1.0, abs(float(v))) for v in x]
            for j in range(self.n):
                for offset in (delta * scales[j], -delta * scales[j]):
                    moved = list(centre)
                    moved[j] += _mpf(offset)
                    if self.successor(moved, u)[1] != signature:
                        return None

            def compute(step: float) -> list[Any]:
                flat = []
                for j in range(self.n):
                    h = _mpf(step) * _mpf(scales[j])
                    plus, minus = list(centre), list(centre)
                    plus[j] += h
                    minus[j] -= h
                    (f_plus, s_plus), (f_minus, s_minus) = (self.successor(plus, u),
                                                            self.successor(minus, u))
                    if s_plus != signature or s_minus != signature:
                        raise Undefined("a switch between the stencil's points")
                    flat += [(a - b) / (2 * h) for a, b in zip(f_plus, f_minus, strict=True)]
                return flat

            columns = _converged(compute, extra)
        except Undefined:
            return None
        if columns is None:
            return None
        n = self.n
        return [[columns[j * n + i] for j in range(n)] for i in range(n)]


#: (digits, central-difference step) per level of :func:`_converged`
_LEVELS = ((DIGITS, 1e-25), (100, 1e-42), (160, 1e-68), (260, 1e-110))
#: two levels agree when they differ by at most this, relative
_AGREE = 1e-20


def _converged(compute: Callable[[float], list[Any]], extra: int = 0) -> list[Any] | None:
    """``compute(step)`` at increasing precision (``extra`` more digits at every level)
    until two successive levels agree."""
    previous = None
    for digits, step in _LEVELS:
        with _ctx.workdps(digits + extra):
            values = compute(step)
        if previous is not None and all(abs(a - b) <= _AGREE * (1 + abs(b))
                                        for a, b in zip(values, previous, strict=True)):
            return values
        previous = values
    return None


def to_float(matrix: list[list[Any]]) -> np.ndarray:
    """A nested list of mpf as a float array."""
    return np.array([[float(v) for v in row] for row in matrix])


def mpf(value: float) -> Any:
    """``value`` as a 60-digit number of the evaluator's context (exactly)."""
    return _mpf(value)
