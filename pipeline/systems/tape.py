"""An expression as plain data: the straight-line program a certificate evaluates on intervals.

A declared system's Jacobian ``∂f/∂x`` is a CasADi expression graph. Flattened into its
instruction list (what CasADi itself executes), it becomes a :class:`Tape`: one operation per
instruction on numbered work slots. Nothing here depends on CasADi, so the certificate that
interprets a tape (:mod:`pipeline.certify`) reads a system's maths without importing the
symbolic library.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["AFFINE_OPERATIONS", "SMOOTH_OPERATIONS", "Instruction", "JacobianTapes", "Tape",
           "dependence",
           "outputs_reached", "producers", "value_numbers"]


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
        ``"none"``, ``"affine"`` (for the others fixed) or ``"general"``
        (:func:`dependence` of the Jacobian's tape).
    names : tuple[str, ...]
        The n + p coordinate names (states, then inputs).
    fields : tuple[str, ...]
        For each of the n entries of f: where it was declared (``system.next.x1``), named in
        a refusal.
    """

    successor: Tape
    jacobian: Tape
    dependence: tuple[str, ...]
    names: tuple[str, ...]
    fields: tuple[str, ...] = ()


#: operations smooth (infinitely differentiable) wherever they are defined: a tape of these
#: alone has a continuously differentiable Jacobian on any box where the enclosure of its
#: derivative flags no domain hazard (no comparison, abs, fmin, fmax, floor, sign, if_else)
SMOOTH_OPERATIONS = frozenset({
    "INPUT", "CONST", "OUTPUT", "ADD", "SUB", "MUL", "DIV", "NEG", "TWICE", "SQ", "INV",
    "SQRT", "EXP", "LOG", "SIN", "COS", "TAN", "ASIN", "ACOS", "ATAN", "SINH", "COSH", "TANH",
    "ATAN2", "POW", "CONSTPOW"})

#: operations through which an affine argument stays affine (MUL and DIV by cases below);
#: every other operation (sin, a comparison, fmin, abs, floor, if_else, ...) is treated as
#: non-affine in everything it reads
AFFINE_OPERATIONS = frozenset({"ADD", "SUB", "NEG", "TWICE"})


def producers(tape: Tape) -> tuple[tuple[int, ...], ...]:
    """For each instruction, the numbers of the instructions that wrote the slots it reads.

    Work slots are reused, so a slot number alone does not identify a value; the last write
    before the read does (``-1`` for an ``INPUT``'s or ``CONST``'s operands, which are not
    slots)."""
    written = [-1] * tape.slots
    result: list[tuple[int, ...]] = []
    for number, instruction in enumerate(tape.instructions):
        if instruction.op in ("INPUT", "CONST"):
            result.append(())
        else:
            result.append(tuple(written[slot] for slot in instruction.inputs))
        if instruction.op != "OUTPUT":
            written[instruction.output] = number
    return tuple(result)


def dependence(tape: Tape) -> tuple[str, ...]:
    """How the tape's outputs depend on each input coordinate: ``"none"``, ``"affine"`` (for
    the other coordinates fixed, every output is an affine function of it) or ``"general"``.

    Sound by construction, by induction over the instructions: each value carries the
    coordinates it depends on and those it may depend on non-affinely. A sum keeps both; a
    product is non-affine in the coordinates both factors depend on; a quotient in all its
    divisor's; every other operation in everything it reads. So a coordinate that reaches an
    output through a comparison, ``sign``, ``floor``, ``fmin``, ``abs``, an ``if_else``
    condition or a boolean operator is ``"general"``: its derivative through them is 0
    almost everywhere, but the output is only piecewise affine (the pieces are what the
    branch and bound sees). Dependence is structural: a coordinate that cancels exactly
    is still reported, which only makes a caller more careful."""
    empty: frozenset[int] = frozenset()
    depends: list[frozenset[int]] = []
    nonaffine: list[frozenset[int]] = []
    out_depends: set[int] = set()
    out_nonaffine: set[int] = set()
    for instruction, reads in zip(tape.instructions, producers(tape), strict=True):
        op = instruction.op
        if op == "INPUT":
            depends.append(frozenset(instruction.inputs))
            nonaffine.append(empty)
            continue
        if op == "CONST":
            depends.append(empty)
            nonaffine.append(empty)
            continue
        d = [depends[r] for r in reads]
        a = [nonaffine[r] for r in reads]
        if op == "OUTPUT":
            out_depends |= d[0]
            out_nonaffine |= a[0]
            depends.append(d[0])
            nonaffine.append(a[0])
            continue
        every = frozenset().union(*d)
        if op in AFFINE_OPERATIONS:
            kind = frozenset().union(*a)
        elif op == "MUL":
            kind = a[0] | a[1] | (d[0] & d[1])
        elif op == "DIV":
            kind = a[0] | d[1]
        else:
            kind = every
        depends.append(every)
        nonaffine.append(kind)
    return tuple("none" if i not in out_depends else
                 "general" if i in out_nonaffine else "affine" for i in range(tape.n_in))


def outputs_reached(tape: Tape) -> tuple[frozenset[int], ...]:
    """For each instruction, the output entries its value flows into."""
    reads = producers(tape)
    reached: list[set[int]] = [set() for _ in tape.instructions]
    for number in range(len(tape.instructions) - 1, -1, -1):
        instruction = tape.instructions[number]
        if instruction.op == "OUTPUT":
            reached[number].add(instruction.output)
        for source in reads[number]:
            if source >= 0:
                reached[source] |= reached[number]
    return tuple(frozenset(r) for r in reached)


def value_numbers(tape: Tape) -> tuple[int, ...]:
    """For each instruction, the first instruction that computes the same value: the same
    operation on the same values (CasADi may compute a comparison twice, as the derivatives
    of an ``fmin`` and an ``fmax`` of the same arguments do; a certificate that fixes the
    outcome of one must fix the other's)."""
    first: dict[tuple[object, ...], int] = {}
    numbers: list[int] = []
    for number, (instruction, reads) in enumerate(zip(tape.instructions, producers(tape),
                                                      strict=True)):
        if instruction.op == "OUTPUT":
            numbers.append(number)
            continue
        key = (instruction.op, tuple(numbers[r] for r in reads),
               instruction.inputs if instruction.op == "INPUT" else (), instruction.constant)
        numbers.append(first.setdefault(key, number))
    return tuple(numbers)
