"""An expression as plain data: the straight-line program a certificate evaluates on intervals.

A declared system's Jacobian ``∂f/∂x`` is a CasADi expression graph. Flattened into its
instruction list (what CasADi itself executes), it becomes a :class:`Tape`: one operation per
instruction on numbered work slots. Nothing here depends on CasADi, so the certificate that
interprets a tape (:mod:`pipeline.certify`) reads a system's maths without importing the
symbolic library.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Instruction", "JacobianTapes", "Tape"]


@dataclass(frozen=True)
class Instruction:
    """One step of a :class:`Tape`.

    Attributes
    ----------
    op : str
        The operation, CasADi's name without ``OP_`` (``ADD``, ``SIN``, ``INPUT``, ...).
    inputs : tuple[int, ...]
        Work slots read (for ``INPUT``: the input's index and the entry within it).
    output : int
        Work slot written (for ``OUTPUT``: the entry of the output it fills).
    constant : float
        The value of a ``CONST`` instruction (0 otherwise).
    """

    op: str
    inputs: tuple[int, ...]
    output: int
    constant: float = 0.0


@dataclass(frozen=True)
class Tape:
    """A function of one flat input vector to one flat output vector, as instructions.

    Attributes
    ----------
    n_in : int
        Length of the input vector (states then inputs: ``(x, u)``).
    n_out : int
        Length of the output vector (for a Jacobian, its entries in column-major order).
    shape_out : tuple[int, int]
        The output as a matrix.
    slots : int
        Number of work slots the instructions use.
    instructions : tuple[Instruction, ...]
    """

    n_in: int
    n_out: int
    shape_out: tuple[int, int]
    slots: int
    instructions: tuple[Instruction, ...]


@dataclass(frozen=True)
class JacobianTapes:
    """What a certificate needs of a system: ``f`` and ``∂f/∂x`` as tapes of ``(x, u)``.

    Attributes
    ----------
    successor : Tape
        ``f(x, u)`` (n × 1), before angles are wrapped: checked for jumps on the box.
    jacobian : Tape
        ``∂f/∂x`` (n × n, entries column-major).
    dependence : tuple[str, ...]
        For each of the n + p coordinates of ``(x, u)``: how ``∂f/∂x`` depends on it,
        ``"none"``, ``"affine"`` (for the others fixed) or ``"general"``.
    names : tuple[str, ...]
        The n + p coordinate names (states, then inputs).
    """

    successor: Tape
    jacobian: Tape
    dependence: tuple[str, ...]
    names: tuple[str, ...]
