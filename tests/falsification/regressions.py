"""Fixed cases: the known hard ones, each on boxes that hold its switch and boxes that avoid it.

The random generator reaches these shapes by itself (``tests/test_falsification.py`` checks
that it does); they are kept here as well so that a fixed bug stays fixed whatever the random
streams do.
"""

from __future__ import annotations

from typing import Any

from tests.falsification.strategies import Case

__all__ = ["REGRESSIONS"]


def _case(nxt: dict[str, str], low: list[float], high: list[float], *,
          inputs: tuple[str, ...] = ("u1",), u: dict[str, Any] | None = None,
          factor: list[list[float]] | None = None, rows: list[int] | None = None,
          rate: bool = False, integrator: str = "euler") -> Case:
    states = list(nxt)
    declaration: dict[str, Any] = {"name": "regression", "states": states,
                                   "inputs": list(inputs), **(u or {"u_max": 0.1}),
                                   "goal": [(lo + hi) / 2 for lo, hi in zip(low, high,
                                                                          strict=True)]}
    if rate:
        declaration.update(rate=nxt, eta=0.1, integrator=integrator)
    else:
        declaration["next"] = nxt
    return Case(declaration=declaration, low=tuple(low), high=tuple(high),
                factor=None if factor is None else tuple(tuple(r) for r in factor),
                rows=None if rows is None else tuple(rows))


_CLIP = {"x1": "x1 + 0.1*clip(2*x1 + u1, -1, 1)"}
_ABS = {"x1": "abs(x1) - abs(x1 - 0.2) + u1"}
_BUMP = {"x1": "x1*if_else(fmax(0.5 - abs(x2), 0), 2, 0.5) + u1", "x2": "0.9*x2"}
_WRAP = {"theta": "theta - 0.05*wrap(theta) + 0.1*u1"}
_FLOOR = {"p": "p + 0.1*floor(p/10)"}
_POWER = {"x1": "0.5*x1*(u1 - 0.999)**u2"}
_SATURATED = {"p": "p + 0.1*v", "v": "v + 0.1*clip(-p - 1.5*v + u1, -1, 1)"}
_TWO_INPUTS = {"low": [-0.1, 1.5], "high": [0.1, 2.5]}

#: (id, case): the brief's hard cases, on and off their switches, with S and rows
REGRESSIONS: list[tuple[str, Case]] = [
    ("clip", _case(_CLIP, [-1.0], [1.0])),
    ("clip-with-sin", _case({**_CLIP, "x2": "0.9*x2 + sin(x1)"}, [-1.0, -1.0], [1.0, 1.0])),
    ("clip-saturated-box", _case(_CLIP, [0.6], [1.0])),
    ("abs-difference", _case(_ABS, [-1.0], [1.0])),
    ("abs-difference-narrow", _case(_ABS, [0.05], [0.15])),
    ("abs-difference-asymmetric", _case(_ABS, [-0.01], [0.3])),
    ("bump-if-else", _case(_BUMP, [-1.0, -1.0], [1.0, 1.0])),
    ("bump-if-else-inside", _case(_BUMP, [-1.0, -0.4], [1.0, 0.4])),
    ("bump-if-else-outside", _case(_BUMP, [-1.0, 0.6], [1.0, 0.9])),
    ("wrap", _case(_WRAP, [-1.0], [1.0])),
    ("wrap-across-pi", _case(_WRAP, [2.0], [4.0])),
    ("wrap-near-pi", _case(_WRAP, [3.0], [3.14])),
    ("floor", _case(_FLOOR, [1.0], [5.0])),
    ("floor-across-10", _case(_FLOOR, [5.0], [15.0])),
    ("floor-at-10", _case(_FLOOR, [9.99], [10.01])),
    ("power-negative-base", _case(_POWER, [-1.0], [1.0], inputs=("u1", "u2"),
                                  u={"input_box": _TWO_INPUTS})),
    ("power-positive-base", _case(_POWER, [-1.0], [1.0], inputs=("u1", "u2"),
                                  u={"input_box": {"low": [1.0, 1.5], "high": [1.2, 2.5]}})),
    ("power-base-through-zero", _case(_POWER, [-1.0], [1.0], inputs=("u1", "u2"),
                                      u={"input_box": {"low": [0.9, 1.5],
                                                       "high": [1.1, 2.5]}})),
    ("saturated-double-integrator", _case(_SATURATED, [-2.0, -2.0], [2.0, 2.0],
                                          u={"u_max": 0.5})),
    ("saturated-double-integrator-S", _case(_SATURATED, [-2.0, -2.0], [2.0, 2.0],
                                            u={"u_max": 0.5},
                                            factor=[[1.0, 0.0], [0.5, 1.2]])),
    ("saturated-double-integrator-rows", _case(_SATURATED, [-2.0, -2.0], [2.0, 2.0],
                                               u={"u_max": 0.5}, rows=[1])),
    ("smooth-peak", _case({"theta": "theta + 0.5*sin(theta - 0.3) + u1"}, [-1.0], [1.0])),
    ("rk4-pendulum", _case({"q": "w", "w": "-sin(q) - 0.1*w + u1"}, [-1.0, -1.0], [1.0, 1.0],
                           rate=True, integrator="rk4")),
    # found by the generator: a constant CasADi folds to NaN or inf makes f non-finite on the
    # whole box while ∂f/∂x stays 1 (to be refused, at the declaration or by the certificate)
    ("constant-nan", _case({"x1": "x1 + 0.5*sqrt(-0.01)"}, [-1.0], [1.0])),
    ("constant-inf", _case({"x1": "x1 + 0.1/(x1 - x1)"}, [-1.0], [1.0])),
]
