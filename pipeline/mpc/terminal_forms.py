"""The terminal sets' constraints, as CVXPY expressions and as rows of a conic template.

:mod:`pipeline.terminal` says what a terminal set *is* (membership, invariance, its input);
this module says how each kind is *written* into the two convex-restriction backends:

- :func:`cvxpy_form` adds ``x_last ∈ X_f`` to a CVXPY problem (:class:`TerminalForm`);
- :func:`conic_form` lays the same rows into a :class:`~pipeline.mpc.conic.ConicTemplate`
  (:class:`ConicTerminalForm`);
- :func:`dense_form` gives the same set as one cone ``‖M y + v‖ <= ρ`` and linear rows on
  the witness, for the condensed QP of :mod:`pipeline.mpc.dense` (:class:`DenseTerminalForm`).

A new terminal kind adds one function to each (registered with ``functools.singledispatch``).
For the hover set the hover point h is a decision variable; the non-convex requirement that
h keeps ``inflation + ρ_E`` from every obstacle is restricted to tangent half-spaces at the
reference h, reloaded every solve.

Every form takes a per-solve ``margin`` >= 0 that backs the set off inside the subproblem only
(plans are always verified on the true set): the ball's radius shrinks by ``margin``; the
hover ellipsoid's ``sqrt(c)`` shrinks by the fraction ``margin``; neither by more than half (a
back-off at or above the size would leave a point).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from pipeline.geometry import halfspaces
from pipeline.mpc.conic import ConicProgram, ConicTemplate
from pipeline.terminal import BallTerminal, HandoverTerminal, HoverTerminal, TerminalSet

__all__ = ["ConicTerminalForm", "DenseTerminalForm", "TerminalForm", "conic_form", "cvxpy_form",
           "dense_form"]


@dataclass
class TerminalForm:
    """A terminal set's part of one CVXPY problem."""

    constraints: list
    #: ``load(witness_ref, inflation, margin)``: set the Parameters before a solve.
    load: Callable[[np.ndarray | None, float, float], None]
    #: ``witness()``: the solution's witness (hover point), or None.
    witness: Callable[[], np.ndarray | None]
    #: The witness as a CVXPY variable, for rows a backend adds on it (None: no witness).
    witness_variable: cp.Variable | None = None
    #: A cost on the witness, added to the objective (0: none).
    cost: cp.Expression | float = 0.0


@dataclass
class ConicTerminalForm:
    """A terminal set's rows of a :class:`~pipeline.mpc.conic.ConicProgram`."""

    #: ``load(program, witness_ref, inflation, margin)``: write the per-solve values.
    load: Callable[[ConicProgram, np.ndarray | None, float, float], None]
    #: ``witness(x)``: the witness (hover point) in the solution vector x, or None.
    witness: Callable[[np.ndarray], np.ndarray | None]
    #: The witness's columns, for rows a backend adds on it (None: no witness).
    witness_columns: np.ndarray | None = None


@dataclass
class DenseTerminalForm:
    """A terminal set as ``‖M y + v‖ <= ρ`` plus linear rows on the witness (dense QP).

    ``y = (u, witness)`` is the condensed QP's decision vector and ``x_m = G u + d`` the
    nominal prediction's last state.
    """

    #: Decision variables of the witness (hover point: 2; ball: 0).
    n_witness: int
    #: ``cone(G, d) -> (M, v)``: the cone's affine map of y, given ``x_m = G u + d``.
    cone: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    #: ``radius(margin) -> ρ``: the cone's radius, backed off by ``margin``.
    radius: Callable[[float], float]
    #: ``rows(witness_ref, inflation) -> (A, low, high)``: linear rows ``low <= A w <= high``
    #: on the witness w (A is (k, n_witness)).
    rows: Callable[[np.ndarray | None, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
    #: ``witness(w)``: the witness from its variables, or None.
    witness: Callable[[np.ndarray], np.ndarray | None]


@functools.singledispatch
def cvxpy_form(terminal: TerminalSet, x_last: cp.Expression,
               slack: cp.Expression | float) -> TerminalForm:
    """Constraints ``x_last ∈ X_f`` (relaxed by ``slack`` >= 0 in phase 1)."""
    raise TypeError(f"no CVXPY formulation of the terminal set {type(terminal).__name__}")


@functools.singledispatch
def conic_form(terminal: TerminalSet, template: ConicTemplate, x_last: np.ndarray,
               slack: int | None) -> ConicTerminalForm:
    """The same constraints on the columns ``x_last`` of a conic template."""
    raise TypeError(f"no conic formulation of the terminal set {type(terminal).__name__}")


@functools.singledispatch
def dense_form(terminal: TerminalSet, n: int, position: tuple[int, ...]) -> DenseTerminalForm:
    """The same set for the condensed QP (states of dimension n)."""
    raise TypeError(f"no dense formulation of the terminal set {type(terminal).__name__}")


_NO_ROWS = (np.zeros((0, 0)), np.zeros(0), np.zeros(0))


def _is_identity(shape: np.ndarray) -> bool:
    return bool(np.array_equal(shape, np.eye(shape.shape[0])))


def _shrunk(size: float, margin: float) -> float:
    """A terminal set's size less the subproblem's back-off, never below half of it: the
    back-off is a margin for one linearisation (plans are verified against the true set), and
    one at or above the size would leave a point, which the dense QP's multiplier search
    cannot reach (a radius of 0 divided by zero)."""
    return size - min(margin, 0.5 * size)


@cvxpy_form.register
def _(terminal: BallTerminal, x_last: cp.Expression,
      slack: cp.Expression | float) -> TerminalForm:
    i, j = terminal.position
    radius = cp.Parameter(nonneg=True, name="terminal_radius", value=terminal.radius)
    offset = x_last[i:j + 1] - terminal.center
    if not _is_identity(terminal.shape):  # the ball's rows stay exactly as they were
        offset = terminal.shape @ offset
    constraint = cp.norm(offset, 2) <= radius + slack

    def load(witness: np.ndarray | None, inflation: float, margin: float) -> None:
        radius.value = _shrunk(terminal.radius, margin)

    return TerminalForm([constraint], load=load, witness=lambda: None)


@conic_form.register
def _(terminal: BallTerminal, template: ConicTemplate, x_last: np.ndarray,
      slack: int | None) -> ConicTerminalForm:
    rows = template.rows("soc", 3)  # (radius + slack, p - center)
    template.rhs(rows[0], terminal.radius)
    if slack is not None:
        template.coefficients(rows[0], slack, -1.0)
    # S (p - center): one entry per nonzero of S (the ball's: its diagonal, as before)
    out, inp = np.nonzero(terminal.shape)
    columns = np.asarray(x_last)[list(terminal.position)]
    template.coefficients(rows[1:][out], columns[inp], -terminal.shape[out, inp])
    template.rhs(rows[1:], -terminal.shape @ terminal.center)

    def load(program: ConicProgram, witness: np.ndarray | None, inflation: float,
             margin: float) -> None:
        program.b[rows[0]] = _shrunk(terminal.radius, margin)

    return ConicTerminalForm(load=load, witness=lambda x: None)


@dense_form.register
def _(terminal: BallTerminal, n: int, position: tuple[int, ...]) -> DenseTerminalForm:
    select = list(terminal.position)
    shape = None if _is_identity(terminal.shape) else terminal.shape

    def cone(G: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if shape is None:
            return G[select], d[select] - terminal.center
        return shape @ G[select], shape @ (d[select] - terminal.center)

    return DenseTerminalForm(
        n_witness=0,
        cone=cone,
        radius=lambda margin: _shrunk(terminal.radius, margin),
        rows=lambda witness, inflation: _NO_ROWS,
        witness=lambda w: None)


def _hover_halfspaces(terminal: HoverTerminal, witness: np.ndarray | None,
                      inflation: float) -> tuple[np.ndarray, np.ndarray]:
    """Tangent half-spaces ``normal · h >= offset`` keeping h clear by ``inflation + ρ_E``."""
    normals, offsets = halfspaces(terminal.obstacles, np.asarray(witness)[None],
                                  np.array([inflation + terminal.reach]))
    return normals[0], offsets[0]


@cvxpy_form.register
def _(terminal: HoverTerminal, x_last: cp.Expression,
      slack: cp.Expression | float) -> TerminalForm:
    h = cp.Variable(2, name="hover_point")
    hover = terminal.embed @ h
    size = cp.Parameter(nonneg=True, name="terminal_size", value=np.sqrt(terminal.level))
    constraints = [
        cp.norm(terminal.sqrt_P @ (x_last - hover), 2) <= size + slack,
        terminal.gain @ (hover - terminal.goal) >= terminal.u_low,
        terminal.gain @ (hover - terminal.goal) <= terminal.u_high,
    ]
    normals = offsets = None
    if terminal.obstacles:
        J = len(terminal.obstacles)
        normals = cp.Parameter((J, 2), name="hover_normals")
        offsets = cp.Parameter(J, name="hover_offsets")
        constraints.append(normals @ h >= offsets - slack)

    def load(witness: np.ndarray | None, inflation: float, margin: float) -> None:
        size.value = np.sqrt(terminal.level) * _shrunk(1.0, margin)
        if normals is not None and offsets is not None:
            normals.value, offsets.value = _hover_halfspaces(terminal, witness, inflation)

    return TerminalForm(constraints, load=load, witness=lambda: np.array(h.value))


@conic_form.register
def _(terminal: HoverTerminal, template: ConicTemplate, x_last: np.ndarray,
      slack: int | None) -> ConicTerminalForm:
    h = template.variable(2)
    n = x_last.size
    # (sqrt(c) + slack, S (x_m - ĥ)) in the second-order cone
    rows = template.rows("soc", n + 1)
    template.rhs(rows[0], np.sqrt(terminal.level))
    template.coefficients(rows[1:, None], x_last[None, :], -terminal.sqrt_P)
    template.coefficients(rows[1:, None], h[None, :], terminal.sqrt_P @ terminal.embed)
    # u_f = K (ĥ - goal) in the input box
    G, offset = terminal.gain @ terminal.embed, terminal.gain @ terminal.goal
    high, low = template.rows("nonneg", G.shape[0]), template.rows("nonneg", G.shape[0])
    template.coefficients(high[:, None], h[None, :], G)
    template.rhs(high, terminal.u_high + offset)
    template.coefficients(low[:, None], h[None, :], -G)
    template.rhs(low, -(terminal.u_low + offset))
    slacks = [rows[0]]
    halfspace_rows = block = None
    if terminal.obstacles:  # normals · h >= offsets - slack
        halfspace_rows = template.rows("nonneg", len(terminal.obstacles))
        block = template.coefficients(halfspace_rows[:, None], h[None, :])
        slacks.append(halfspace_rows)
    if slack is not None:
        for r in slacks:
            template.coefficients(r, slack, -1.0)

    def load(program: ConicProgram, witness: np.ndarray | None, inflation: float,
             margin: float) -> None:
        program.b[rows[0]] = np.sqrt(terminal.level) * _shrunk(1.0, margin)
        if block is not None:
            normals, offsets = _hover_halfspaces(terminal, witness, inflation)
            program.set(block, -normals)
            program.b[halfspace_rows] = -offsets

    return ConicTerminalForm(load=load, witness=lambda x: np.array(x[h]))


@dense_form.register
def _(terminal: HoverTerminal, n: int, position: tuple[int, ...]) -> DenseTerminalForm:
    S, SE = terminal.sqrt_P, terminal.sqrt_P @ terminal.embed
    # u_f = K (ĥ - goal) in the input box
    G, offset = terminal.gain @ terminal.embed, terminal.gain @ terminal.goal
    box = (G, terminal.u_low + offset, terminal.u_high + offset)

    def rows(witness: np.ndarray | None, inflation: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not terminal.obstacles:
            return box
        normals, offsets = _hover_halfspaces(terminal, witness, inflation)  # normals · h >= offsets
        return (np.vstack([G, normals]), np.concatenate([box[1], offsets]),
                np.concatenate([box[2], np.full(offsets.shape, 1e30)]))

    return DenseTerminalForm(
        n_witness=2,
        cone=lambda G_m, d_m: (np.hstack([S @ G_m, -SE]), S @ d_m),  # S (x_m - ĥ)
        radius=lambda margin: float(np.sqrt(terminal.level)) * max(1.0 - margin, 0.0),
        rows=rows,
        witness=lambda w: np.array(w))


# --- the handover set: a free hover point h; its rows on (x_m, h) come with each solve
# (SubproblemData.terminal_rows) and the backends lay them on x_m and witness_*

@cvxpy_form.register
def _(terminal: HandoverTerminal, x_last: cp.Expression,
      slack: cp.Expression | float) -> TerminalForm:
    h = cp.Variable(2, name="handover_point")
    # w‖h - c‖² without its constant w‖c‖², as the conic and dense forms write it
    cost = terminal.weight * (cp.sum_squares(h) - 2 * terminal.center @ h)
    return TerminalForm([], load=lambda witness, inflation, margin: None,
                        witness=lambda: np.array(h.value), witness_variable=h, cost=cost)


@conic_form.register
def _(terminal: HandoverTerminal, template: ConicTemplate, x_last: np.ndarray,
      slack: int | None) -> ConicTerminalForm:
    h = template.variable(2)
    if terminal.weight:  # w‖h - c‖² without its constant
        template.quadratic_cost(h, terminal.weight)
        template.linear_cost(h, -2.0 * terminal.weight * terminal.center)
    return ConicTerminalForm(load=lambda program, witness, inflation, margin: None,
                             witness=lambda x: np.asarray(x)[h].copy(), witness_columns=h)


@dense_form.register
def _(terminal: HandoverTerminal, n: int, position: tuple[int, ...]) -> DenseTerminalForm:
    return DenseTerminalForm(
        n_witness=2,
        cone=lambda G, d: (np.zeros((0, G.shape[1] + 2)), np.zeros(0)),
        radius=lambda margin: np.inf,
        rows=lambda witness, inflation: (np.zeros((0, 2)), np.zeros(0), np.zeros(0)),
        witness=lambda w: np.asarray(w, dtype=float).copy())
