"""Sparse conic programs with a fixed sparsity pattern and numbers that change between solves.

Clarabel's standard form is ``min ½ xᵀPx + qᵀx  s.t.  Ax + s = b, s ∈ K``. An SCP iteration of
the MPC changes only numbers (Jacobians, tangent half-spaces, the trust region), never which
entries exist, so the program is laid out once:

- :class:`ConicTemplate` collects variables, cone blocks of rows and coefficient blocks;
- :meth:`ConicTemplate.compile` builds the CSC matrices once and remembers, for every
  coefficient block, where its entries sit in ``A.data``;
- :class:`ConicProgram` writes new values straight into those positions (``O(nnz)`` numpy
  assignments, no sorting, no sparse-matrix construction), and :class:`ClarabelSession`
  re-solves through Clarabel's data update, which keeps the KKT system's symbolic
  factorisation. Structural zeros are kept (``input_sparse_dropzeros = False``), so an entry
  that happens to be 0 in one iteration still has its slot in the next.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
from numpy.typing import ArrayLike
from scipy import sparse

from pipeline.mpc.base import SolverStatus

__all__ = ["STATUS", "ClarabelSession", "Coefficients", "ConicProgram", "ConicTemplate"]

#: Clarabel's statuses in CVXPY's words (as cvxpy's clarabel_conif maps them), so both paths
#: of the MPC record the same strings.
STATUS = {
    "Solved": SolverStatus.OPTIMAL,
    "AlmostSolved": SolverStatus.OPTIMAL_INACCURATE,
    "PrimalInfeasible": SolverStatus.INFEASIBLE,
    "AlmostPrimalInfeasible": SolverStatus.INFEASIBLE_INACCURATE,
    "DualInfeasible": SolverStatus.UNBOUNDED,
    "AlmostDualInfeasible": SolverStatus.UNBOUNDED_INACCURATE,
    "MaxIterations": SolverStatus.USER_LIMIT,
    "MaxTime": SolverStatus.USER_LIMIT,
    "NumericalError": SolverStatus.SOLVER_ERROR,
    "InsufficientProgress": SolverStatus.SOLVER_ERROR,
    "Unsolved": SolverStatus.SOLVER_ERROR,
}

_KINDS = ("zero", "nonneg", "soc")


@dataclass(frozen=True)
class Coefficients:
    """A block of entries of A, in the order its values are written (``values.ravel()``)."""

    first: int  # index of the block's first entry in the template's entry list
    shape: tuple[int, ...]


class ConicTemplate:
    """Builder of a :class:`ConicProgram` (variables, rows, entries, objective)."""

    def __init__(self) -> None:
        self.n_variables = 0
        self.n_rows = 0
        self._cones: list[tuple[str, int]] = []
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._values: list[np.ndarray] = []
        self._n_entries = 0
        self._b: dict[int, float] = {}
        self._linear: list[tuple[np.ndarray, np.ndarray]] = []
        self._p_diagonal: dict[int, float] = {}

    def variable(self, *shape: int) -> np.ndarray:
        """New variables; returns their column indices with the given shape."""
        size = int(np.prod(shape)) if shape else 1
        index = np.arange(self.n_variables, self.n_variables + size).reshape(shape)
        self.n_variables += size
        return index

    def rows(self, kind: str, count: int) -> np.ndarray:
        """A new block of ``count`` rows in cone ``kind`` (one cone of that size for "soc")."""
        if kind not in _KINDS:
            raise ValueError(f"cone kind {kind!r} is not one of {_KINDS}")
        index = np.arange(self.n_rows, self.n_rows + count)
        self.n_rows += count
        if kind != "soc" and self._cones and self._cones[-1][0] == kind:
            self._cones[-1] = (kind, self._cones[-1][1] + count)  # merge adjacent blocks
        else:
            self._cones.append((kind, count))
        return index

    def coefficients(self, rows: ArrayLike, cols: ArrayLike,
                     values: ArrayLike = 0.0) -> Coefficients:
        """Entries ``A[rows, cols] = values`` (broadcast together); returns their handle."""
        rows, cols, values = np.broadcast_arrays(np.asarray(rows), np.asarray(cols),
                                                 np.asarray(values, dtype=float))
        block = Coefficients(self._n_entries, rows.shape)
        self._rows.append(rows.ravel())
        self._cols.append(cols.ravel())
        self._values.append(values.ravel().copy())
        self._n_entries += rows.size
        return block

    def rhs(self, rows: np.ndarray, values: float | np.ndarray) -> None:
        """Constant ``b[rows] = values``; rows not given stay 0 (or are set per solve)."""
        rows, values = np.broadcast_arrays(np.asarray(rows), np.asarray(values, dtype=float))
        self._b.update(zip(rows.ravel().tolist(), values.ravel().tolist(), strict=True))

    def linear_cost(self, cols: ArrayLike, values: ArrayLike) -> None:
        """Add ``values · x[cols]`` to the objective."""
        cols, values = np.broadcast_arrays(np.asarray(cols), np.asarray(values, dtype=float))
        self._linear.append((cols.ravel(), values.ravel().copy()))

    def quadratic_cost(self, cols: np.ndarray, weights: float | np.ndarray) -> None:
        """Add ``Σ weights · x[cols]²`` to the objective (a diagonal P)."""
        cols, weights = np.broadcast_arrays(np.asarray(cols), np.asarray(weights, dtype=float))
        for c, w in zip(cols.ravel().tolist(), weights.ravel().tolist(), strict=True):
            self._p_diagonal[c] = self._p_diagonal.get(c, 0.0) + 2.0 * w  # Clarabel has ½ xᵀPx

    def compile(self) -> ConicProgram:
        """Lay the program out in CSC form; afterwards only values change."""
        rows = np.concatenate(self._rows) if self._rows else np.zeros(0, int)
        cols = np.concatenate(self._cols) if self._cols else np.zeros(0, int)
        values = np.concatenate(self._values) if self._values else np.zeros(0)
        if rows.size and (rows.max() >= self.n_rows or cols.max() >= self.n_variables):
            raise ValueError("an entry lies outside the declared rows or variables")
        order = np.lexsort((rows, cols))  # CSC: by column, then row
        keys = cols[order] * self.n_rows + rows[order]
        if np.any(keys[1:] == keys[:-1]):
            raise ValueError("two coefficient blocks write the same entry of A")
        position = np.empty_like(order)
        position[order] = np.arange(order.size)
        A = sparse.csc_matrix((values[order], rows[order], np.searchsorted(
            cols[order], np.arange(self.n_variables + 1))), shape=(self.n_rows, self.n_variables))
        b = np.zeros(self.n_rows)
        if self._b:
            b[list(self._b)] = list(self._b.values())
        q = np.zeros(self.n_variables)
        for cols_, values_ in self._linear:
            np.add.at(q, cols_, values_)
        diagonal = np.array(sorted(self._p_diagonal), dtype=int)
        P = sparse.csc_matrix(
            ([self._p_diagonal[c] for c in diagonal.tolist()], diagonal,
             np.searchsorted(diagonal, np.arange(self.n_variables + 1))),
            shape=(self.n_variables, self.n_variables))
        return ConicProgram(A=A, b=b, q=q, P=P, cones=list(self._cones), position=position)


class ConicProgram:
    """A compiled program: CSC ``A``, ``b``, ``q``, upper-triangular ``P`` and the cones.

    Values are written in place with :meth:`set` (A's entries) and by indexing ``b``.
    """

    def __init__(self, *, A: sparse.csc_matrix, b: np.ndarray, q: np.ndarray,
                 P: sparse.csc_matrix, cones: list[tuple[str, int]],
                 position: np.ndarray) -> None:
        self.A, self.b, self.q, self.P = A, b, q, P
        self.cones = cones
        self._position = position

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, variables)."""
        return self.A.shape

    def set(self, block: Coefficients, values: np.ndarray) -> None:
        """Overwrite a coefficient block's entries with ``values`` (its shape, or broadcast)."""
        size = int(np.prod(block.shape))
        where = self._position[block.first:block.first + size]
        self.A.data[where] = np.broadcast_to(values, block.shape).ravel()

    def clarabel_cones(self) -> list:
        """The cone list in Clarabel's types."""
        make = {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
                "soc": clarabel.SecondOrderConeT}
        return [make[kind](size) for kind, size in self.cones]


class ClarabelSession:
    """Repeated solves of one :class:`ConicProgram` by one Clarabel solver.

    Parameters
    ----------
    program : ConicProgram
    options : dict
        Clarabel settings by name (e.g. ``max_threads``, ``tol_gap_rel``); unknown names are
        rejected here, not inside the solver.

    Notes
    -----
    With ``iterative_refinement_enable = False`` each interior-point iteration costs about
    half (measured on the unicycle's programs), but on harder programs the solver may stop
    at "AlmostSolved" (the quadrotor's, measured). Such a solve is repeated once by a second
    solver with refinement on, so the setting trades time, never answers; ``retries``
    counts the repeats.

    A data update keeps the equilibration (scaling) computed when the solver was built, so
    a solve's last digits depend on the program the solver was built with. :meth:`reset`
    drops the solvers; the MPC resets at the start of every trajectory, so a trajectory's
    results depend on its own history only, not on which trajectories a worker ran before.
    With ``equilibrate_enable = False`` nothing a solver keeps depends on the data it was
    built with (the KKT system's symbolic factorisation depends on the sparsity only, and an
    interior-point solve starts afresh), so :meth:`reset` keeps the solvers: a trajectory
    then costs no set-up, and its answers are still its own (tested bit for bit).
    """

    def __init__(self, program: ConicProgram, options: dict | None = None) -> None:
        self.program = program
        self._options = dict(options or {})
        self.settings = self._settings(self._options)
        # Clarabel's solvers and last solution (Clarabel has no type information)
        self._solver: Any = None
        self._careful: Any = None
        self.solution: Any = None
        self.retries = 0
        #: wall-clock seconds of the last solve: set-up or data update and Clarabel's solve,
        #: retry included (Clarabel's own solve_time also counts set-up since it was built)
        self.solve_time = 0.0

    def reset(self) -> None:
        """Build the solvers afresh at the next solve, unless nothing they keep depends on
        the data they were built with (no equilibration)."""
        if self.settings.equilibrate_enable:
            self._solver = self._careful = None

    @staticmethod
    def _settings(options: dict, **overrides) -> clarabel.DefaultSettings:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for name, value in {**options, **overrides}.items():
            if not hasattr(settings, name):
                raise ValueError(f"mpc.solver_options.{name}: not a Clarabel setting")
            setattr(settings, name, value)
        # data updates need the problem's structure untouched by the solver
        settings.presolve_enable = False
        settings.input_sparse_dropzeros = False
        return settings

    def _solve_with(self, solver):
        p = self.program
        # q is fixed when the program is compiled: only A and b change between solves
        solver.update(A=p.A.data, b=p.b)
        return solver.solve()

    def solve(self) -> SolverStatus:
        """Solve with the program's current values; returns the status in CVXPY's words."""
        p = self.program
        start = time.perf_counter()
        if self._solver is None:
            self._solver = clarabel.DefaultSolver(p.P, p.q, p.A, p.b, p.clarabel_cones(),
                                                  self.settings)
            self.solution = self._solver.solve()
        else:
            self.solution = self._solve_with(self._solver)
        if (str(self.solution.status) != "Solved"
                and not self.settings.iterative_refinement_enable):
            if self._careful is None:
                careful = self._settings(self._options, iterative_refinement_enable=True)
                self._careful = clarabel.DefaultSolver(p.P, p.q, p.A, p.b, p.clarabel_cones(),
                                                       careful)
                self.solution = self._careful.solve()
            else:
                self.solution = self._solve_with(self._careful)
            self.retries += 1
        self.solve_time = time.perf_counter() - start
        return STATUS.get(str(self.solution.status), SolverStatus.SOLVER_ERROR)

    @property
    def x(self) -> np.ndarray:
        """The last primal solution."""
        return np.asarray(self.solution.x)

    @property
    def objective(self) -> float:
        """The last objective value (without constants the caller added)."""
        return float(self.solution.obj_val)
