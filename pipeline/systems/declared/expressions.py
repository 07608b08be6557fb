"""Expressions of a declared system: a whitelist of Python syntax, built into CasADi symbols.

The text of an expression is never evaluated. It is parsed by :mod:`ast`, every node is
checked against a fixed list (numbers, the declared names, arithmetic, comparisons, boolean
``and``/``or``/``not``, ``a if c else b`` and calls of the functions in :data:`FUNCTIONS`), and
the tree is then built, node by node, into a CasADi ``SX`` expression. Anything else (an
attribute, a subscript, a lambda, a keyword argument, a string, an unknown name or function)
is refused with a :class:`~pipeline.errors.ParameterError` naming the field, the offending
piece and what is allowed.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping
from typing import Any

import casadi as ca

from pipeline.errors import ParameterError

__all__ = ["FUNCTIONS", "build", "names_in"]


def _wrap(a: ca.SX) -> ca.SX:
    # π - mod(π - a, 2π), as pipeline.systems.base.wrap_angle: into (-π, π]
    b = math.pi - a
    return math.pi - (b - 2.0 * math.pi * ca.floor(b / (2.0 * math.pi)))


#: The functions an expression may call: name -> (number of arguments, builder).
# builders return CasADi expressions (SX, or DM on constants): Any to a type checker
FUNCTIONS: dict[str, tuple[int, Callable[..., Any]]] = {
    "sin": (1, ca.sin), "cos": (1, ca.cos), "tan": (1, ca.tan),
    "asin": (1, ca.asin), "acos": (1, ca.acos), "atan": (1, ca.atan),
    "atan2": (2, ca.atan2),
    "sinh": (1, ca.sinh), "cosh": (1, ca.cosh), "tanh": (1, ca.tanh),
    "exp": (1, ca.exp), "log": (1, ca.log), "sqrt": (1, ca.sqrt),
    "abs": (1, ca.fabs), "sign": (1, ca.sign), "floor": (1, ca.floor), "ceil": (1, ca.ceil),
    "fmin": (2, ca.fmin), "fmax": (2, ca.fmax),
    "hypot": (2, lambda a, b: ca.sqrt(a * a + b * b)),
    "clip": (3, lambda a, lo, hi: ca.fmin(ca.fmax(a, lo), hi)),
    # into (-π, π], as the angle coordinates are wrapped
    "wrap": (1, _wrap),
    # if_else(c, a, b): a where c holds, else b (both evaluated; no NaN leaks from the other)
    "if_else": (3, lambda c, a, b: ca.if_else(c, a, b)),
}

#: Named constants every expression may use.
CONSTANTS = {"pi": math.pi}

_Operator = Callable[[Any, Any], Any]  # on CasADi expressions
_BINARY: dict[type[ast.AST], _Operator] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}
_COMPARE: dict[type[ast.AST], _Operator] = {
    ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b}
_ALLOWED_SYNTAX = ("numbers, the declared names, + - * / ** (not ^), unary -, comparisons "
                   "< <= > >=, and/or/not, 'a if c else b' and calls of "
                   + ", ".join(sorted(FUNCTIONS)))


def _parse(text: Any, field: str) -> ast.expr:
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise ParameterError(field, text, "an expression (a string or a number)")
    source = str(text)
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError as error:
        raise ParameterError(field, source, f"a Python-syntax expression ({error.msg})") from None
    return tree.body


def names_in(text: Any, field: str) -> set[str]:
    """The names an expression refers to (functions excluded); its syntax is not checked."""
    return {node.id for node in ast.walk(_parse(text, field)) if isinstance(node, ast.Name)
            and node.id not in FUNCTIONS}


def build(text: Any, symbols: Mapping[str, ca.SX], field: str) -> ca.SX:
    """The CasADi expression of ``text`` over ``symbols`` (name -> scalar SX or number).

    Raises
    ------
    ParameterError
        Naming ``field`` for anything outside the whitelist (module docstring).
    """
    names = sorted(symbols)

    def refuse(what: str) -> ParameterError:
        return ParameterError(field, str(text), f"{_ALLOWED_SYNTAX}; names: {', '.join(names)} "
                                                f"({what})")

    def visit(node: ast.AST) -> Any:  # a CasADi expression: SX, or DM where constant
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise refuse(f"the constant {node.value!r} is not a number")
            return ca.SX(float(node.value))
        if isinstance(node, ast.Name):
            if node.id in symbols:
                return symbols[node.id]
            if node.id in CONSTANTS:
                return ca.SX(CONSTANTS[node.id])
            if node.id in FUNCTIONS:
                raise refuse(f"the function {node.id!r} is not called")
            raise refuse(f"unknown name {node.id!r}")
        if isinstance(node, ast.BinOp):
            if isinstance(node.op, ast.BitXor):
                raise refuse("'^' is not a power: write '**'")
            if type(node.op) not in _BINARY:
                raise refuse(f"the operator {type(node.op).__name__} is not allowed")
            return _BINARY[type(node.op)](visit(node.left), visit(node.right))
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return -visit(node.operand)
            if isinstance(node.op, ast.UAdd):
                return visit(node.operand)
            if isinstance(node.op, ast.Not):
                return ca.logic_not(visit(node.operand))
            raise refuse(f"the operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.Compare):
            left, result = visit(node.left), None
            for op, comparator in zip(node.ops, node.comparators, strict=True):
                if type(op) not in _COMPARE:
                    raise refuse(f"the comparison {type(op).__name__} is not allowed")
                right = visit(comparator)
                term = _COMPARE[type(op)](left, right)
                result = term if result is None else ca.logic_and(result, term)
                left = right
            assert result is not None  # a Compare has at least one operator
            return result
        if isinstance(node, ast.BoolOp):
            combine = ca.logic_and if isinstance(node.op, ast.And) else ca.logic_or
            values = [visit(v) for v in node.values]
            result = values[0]
            for value in values[1:]:
                result = combine(result, value)
            return result
        if isinstance(node, ast.IfExp):
            return ca.if_else(visit(node.test), visit(node.body), visit(node.orelse))
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise refuse(f"only calls of the listed functions ({ast.unparse(node.func)})")
            name = node.func.id
            if name not in FUNCTIONS:
                raise refuse(f"unknown function {name!r}")
            if node.keywords:
                raise refuse(f"{name} takes no keyword arguments")
            arity, builder = FUNCTIONS[name]
            if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
                raise refuse(f"{name} takes {arity} argument{'s' * (arity > 1)}, "
                             f"{len(node.args)} given")
            return builder(*(visit(a) for a in node.args))
        raise refuse(f"{type(node).__name__} syntax is not allowed")

    expression: ca.SX = visit(_parse(text, field))
    return expression
