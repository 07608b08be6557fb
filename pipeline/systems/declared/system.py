"""A declared system as a :class:`~pipeline.systems.System`: CasADi functions of its expressions.

The expressions (:mod:`pipeline.systems.declared.declaration`) are built once into CasADi
``Function`` objects: the wrapped successor, the chart-continuous successor that rollouts
chain, and the exact symbolic Jacobians ``∂f/∂x`` and ``∂f/∂u``. CasADi evaluates them in
compiled code; a batch of states is one call of the function mapped over the batch, a
rollout over m steps one call of a ``mapaccum`` of the step, and a linearisation of a whole
batch of rollouts one call of the Jacobians. Small batches (what the MPC's every step asks
for) go through CasADi's ``FunctionBuffer`` on preallocated numpy arrays, which skips the
conversion to and from ``DM`` (about 7 µs for a 20-step unicycle rollout here, against about
200 µs through the ordinary call); ``make bench`` times declared against hand-written.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from pipeline.systems.base import PathConstraints, System
from pipeline.systems.declared.checks import refusal, shown
from pipeline.systems.declared.declaration import Declaration, declare
from pipeline.systems.declared.expressions import FUNCTIONS
from pipeline.systems.declared.tape import tape_of
from pipeline.systems.tape import JacobianTapes, Tape, dependence

__all__ = ["DeclaredSystem"]

_wrap = FUNCTIONS["wrap"][1]
#: Batches up to this size are evaluated through cached buffers (one per size).
_BUFFERED = 256


class _Evaluator:
    """A CasADi function on batches of its inputs' columns: ``(N, rows_in)`` numpy arrays in,
    ``(N, rows_out, cols_out)`` out, through one cached ``FunctionBuffer`` per small N.

    An input of several columns is given flat, column-major (``(N, rows * cols)``)."""

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_out()):
            # buffers carry nonzeros only: every output must be dense
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"{function.name()}: output {i} is sparse (densify it)")
        self.function = function
        self._buffers: dict[int, tuple[Any, ...]] = {}

    def _buffer(self, count: int) -> tuple[Any, ...]:
        if count not in self._buffers:
            mapped = self.function if count == 1 else self.function.map(count)
            # CasADi's stubs ask for a size that its FunctionBuffer does not take
            buffer: Any
            buffer, evaluate = mapped.buffer()
            # column-major (rows, N) is row-major (N, rows): the batch layout we keep
            args: list[np.ndarray] = [np.zeros((count, self.function.numel_in(i)))
                                      for i in range(self.function.n_in())]
            results: list[np.ndarray] = [np.zeros((count, *self.function.size_out(i)[::-1]))
                                         for i in range(self.function.n_out())]
            for i, array in enumerate(args):
                buffer.set_arg(i, array.data)  # a memoryview of the array
            for i, array in enumerate(results):
                buffer.set_res(i, array.data)
            self._buffers[count] = (buffer, evaluate, args, results)
        return self._buffers[count]

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        count = inputs[0].shape[0]
        if count == 0:
            return [np.zeros((0, *self.function.size_out(i)))
                    for i in range(self.function.n_out())]
        if count > _BUFFERED:
            outputs = self.function(*(a.T for a in inputs))
            outputs = outputs if isinstance(outputs, tuple) else (outputs,)
            result = []
            for i, value in enumerate(outputs):
                rows, cols = self.function.size_out(i)
                array = np.asarray(value, dtype=float).reshape(rows, count, cols)
                result.append(array.transpose(1, 0, 2))
            return result
        buffer, evaluate, args, results = self._buffer(count)
        for target, value in zip(args, inputs, strict=True):
            target[...] = value.reshape(count, -1)
        evaluate()
        if buffer.ret() != 0:
            raise FloatingPointError(f"CasADi evaluation of {self.function.name()} failed "
                                     f"(return code {buffer.ret()})")
        # stored (N, cols, rows) column-major per item: swap to (N, rows, cols)
        return [r.transpose(0, 2, 1).copy() for r in results]


class DeclaredSystem(System):
    """The system of a declaration (a ``system`` block with ``rate:`` or ``next:``).

    Parameters
    ----------
    declaration : mapping
        The ``system`` block (:mod:`pipeline.systems.declared.declaration`).

    Attributes
    ----------
    goal : numpy.ndarray
        Where the declared stabiliser steers.
    gain, riccati : numpy.ndarray
        Only with ``stabiliser: {kind: lqr}``: the LQR gain K and Riccati matrix P (what the
        hover and handover terminal sets use).
    """

    def __init__(self, declaration: dict[str, Any]) -> None:
        model = declare(declaration)
        self._model = model
        self.name = model.name
        self.state_names = model.state_names
        self.input_names = model.input_names
        self.angle_indices = model.angle_indices
        self.u_low, self.u_high = model.u_low, model.u_high
        self.goal = model.goal
        self.paper_lipschitz = model.paper_lipschitz
        self.plane_names = model.plane_names
        if model.gain is not None:
            self.gain, self.riccati = model.gain, model.riccati
        x, u, f = model.x, model.u, model.successor
        wrapped = ca.vertcat(*[_wrap(f[i]) if i in self.angle_indices else f[i]
                               for i in range(self.n)])
        # the successor in the chart of x (angles continuous along a rollout)
        chained = ca.vertcat(*[x[i] + _wrap(f[i] - x[i]) if i in self.angle_indices else f[i]
                               for i in range(self.n)])
        dense = ca.densify
        self._step = _Evaluator(ca.Function("step", [x, u], [dense(wrapped)]))
        self._chained = ca.Function("chained", [x, u], [dense(chained)])
        self._jacobians = _Evaluator(ca.Function("jacobians", [x, u], [
            dense(ca.jacobian(f, x)), dense(ca.jacobian(f, u))]))
        self._raw = _Evaluator(ca.Function("successor", [x, u], [dense(f)]))
        self._body = None if model.body is None else _Evaluator(
            ca.Function("body", [x], [dense(model.body)]))
        #: a declared body that is the first two states themselves is not a separate point
        self._body_is_position = model.body is not None and all(
            ca.SX(model.body[i] - x[i]).is_zero() for i in range(2))
        self._body_jacobian = None if model.body is None else _Evaluator(
            ca.Function("body_jacobian", [x], [dense(ca.jacobian(model.body, x))]))
        self._rollouts: dict[int, _Evaluator] = {}
        self._tapes: JacobianTapes | None = None
        self._curvature: Tape | None = None

    @property
    def declaration(self) -> Declaration:
        """The parsed declaration (symbols and closed-loop expressions)."""
        return self._model

    def __reduce__(self) -> tuple[Any, ...]:
        # CasADi functions are rebuilt from the declaration (plain data) in another process
        return (type(self), (dict(self._model.source),))

    def jacobian_tapes(self) -> JacobianTapes:
        """``f`` and ``∂f/∂x`` as instruction tapes, with how the Jacobian depends on each
        coordinate (what :mod:`pipeline.certify` encloses on a box)."""
        if self._tapes is None:
            x, u, f = self._model.x, self._model.u, self._model.successor
            jacobian = tape_of(ca.Function("jac_x", [x, u], [ca.densify(ca.jacobian(f, x))]))
            self._tapes = JacobianTapes(
                successor=tape_of(ca.Function("successor", [x, u], [ca.densify(f)])),
                jacobian=jacobian, dependence=dependence(jacobian),
                names=(*self.state_names, *self.input_names), fields=self._model.fields)
        return self._tapes

    def curvature_tape(self) -> Tape:
        """``∂ vec(∂f/∂x) / ∂(x, u)`` as a tape (n² × (n + p), column-major): the slopes of
        the Jacobian that the certificate's second-order bound encloses."""
        if self._curvature is None:
            x, u, f = self._model.x, self._model.u, self._model.successor
            self._curvature = tape_of(ca.Function("curvature", [x, u], [ca.densify(
                ca.jacobian(ca.vec(ca.jacobian(f, x)), ca.vertcat(x, u)))]))
        return self._curvature

    @property
    def body_declared(self) -> bool:
        """Whether the declaration names a ``body`` other than the first two states."""
        return self._body is not None and not self._body_is_position

    def body_tapes(self) -> JacobianTapes | None:
        """The declared body ``p(x)`` and ``∂p/∂x`` as tapes of x (None without a body): what
        :mod:`pipeline.certify.body` encloses to bound the body's error in the tube."""
        if self._model.body is None:
            return None
        x, body = self._model.x, self._model.body
        jacobian = tape_of(ca.Function("body_jac", [x], [ca.densify(ca.jacobian(body, x))]))
        return JacobianTapes(successor=tape_of(ca.Function("body", [x], [ca.densify(body)])),
                             jacobian=jacobian, dependence=dependence(jacobian),
                             names=self.state_names,
                             fields=("system.body[0]", "system.body[1]"))

    def body_jacobian(self, states: np.ndarray) -> np.ndarray:
        """``∂p/∂x`` of the declared body at states (..., n), shape (..., 2, n)."""
        if self._body_jacobian is None:
            raise ValueError(f"{self.name} declares no body")
        s = np.asarray(states, dtype=float)
        return self._body_jacobian(s.reshape(-1, self.n))[0].reshape(*s.shape[:-1], 2, self.n)

    # --- evaluation ---------------------------------------------------------------------------

    def _columns(self, function: _Evaluator, x: np.ndarray, u: np.ndarray) -> list[np.ndarray]:
        """``function`` at every (x, u) of a batch, each output as (..., rows, cols)."""
        x, u = self._batch(x, u)
        batch = x.shape[:-1]
        outputs = function(x.reshape(-1, self.n), u.reshape(-1, self.p))
        return [value.reshape(*batch, *value.shape[1:]) for value in outputs]

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._columns(self._step, x, u)[0][..., 0]

    def successor(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``f(x, u)`` before the angles are wrapped (what the declared expressions give)."""
        return self._columns(self._raw, x, u)[0][..., 0]

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._columns(self._jacobians, x, u)[0]

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._columns(self._jacobians, x, u)[1]

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(∂f/∂x, ∂f/∂u)`` in one call."""
        jx, ju = self._columns(self._jacobians, x, u)
        return jx, ju

    def path_constraints(self) -> PathConstraints | None:
        """The declared ``state_box`` as rows ``±x_i <= ±bound`` (None without one)."""
        low, high = self._model.state_low, self._model.state_high
        rows, bounds = [], []
        for i in range(self.n):
            if np.isfinite(high[i]):
                rows.append(np.eye(self.n)[i])
                bounds.append(high[i])
            if np.isfinite(low[i]):
                rows.append(-np.eye(self.n)[i])
                bounds.append(-low[i])
        if not rows:
            return None
        G = np.array(rows)
        return PathConstraints(G=G, H=np.zeros((G.shape[0], self.p)), g=np.array(bounds),
                               label="state box")

    def body_position(self, states: np.ndarray) -> np.ndarray:
        if self._body is None:
            return super().body_position(states)
        s = np.asarray(states, dtype=float)
        return self._body(s.reshape(-1, self.n))[0].reshape(*s.shape[:-1], 2)

    def rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`System.rollout` as one CasADi ``mapaccum`` call per initial state."""
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        u = np.asarray(u, dtype=float)
        m = u.shape[0]
        states = np.empty((m + 1, *x0.shape))
        states[0] = x0
        if m == 0:
            return states
        if m not in self._rollouts:
            self._rollouts[m] = _Evaluator(self._chained.mapaccum(f"rollout_{m}", m))
        roll = self._rollouts[m]
        inputs = u.reshape(1, -1)  # (m, p) row-major is the (p, m) input column-major
        for b in range(x0.shape[0]):
            # the output (n, m) arrives as (1, n, m)
            states[1:, b] = roll(x0[b:b + 1], inputs)[0][0].T
        return states

    def linearise(self, rollouts: np.ndarray, u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`System.linearise` with both Jacobians of every state in one call."""
        states, after = rollouts[:-1], rollouts[1:]
        inputs = np.broadcast_to(u[:, None], (*states.shape[:2], u.shape[1]))
        A, B = self.jacobians(states, inputs)
        c = after - np.einsum("kbij,kbj->kbi", A, states) - np.einsum("kbij,kbj->kbi", B, inputs)
        return A, B, c

    # --- checks -------------------------------------------------------------------------------

    def check_finite_at(self, x0: np.ndarray, field: str = "system.x0") -> None:
        """Refuse a declaration whose successor or Jacobians are not finite at ``(x0, 0)``.

        Raises
        ------
        ParameterError
            Naming the expression's field (``system.rate.v``) and the value at x0.
        """
        x0 = np.asarray(x0, dtype=float)
        zero = np.zeros(self.p)
        value = self.successor(x0, zero)
        jx, ju = self.jacobians(x0, zero)
        for i in range(self.n):
            if not (np.isfinite(value[i]) and np.all(np.isfinite(jx[i]))
                    and np.all(np.isfinite(ju[i]))):
                raise refusal(self._model.fields[i], self._model.texts[i],
                              f"an expression finite, with finite derivatives, at {field} = "
                              f"{shown(x0.tolist())!r}, u = 0 (it gives {value[i]})")

