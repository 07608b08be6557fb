"""CasADi functions flattened into :class:`~pipeline.systems.tape.Tape` data.

CasADi executes an ``SX`` function as a straight-line list of instructions on work slots
(``Function.instruction_id`` / ``instruction_input`` / ``instruction_output``); the list is
copied here as plain data, so an interval interpreter elsewhere can evaluate the same maths.
"""

from __future__ import annotations

import casadi as ca

from pipeline.systems.tape import Instruction, Tape

__all__ = ["tape_of"]

_NAMES = {getattr(ca, name): name[3:] for name in dir(ca) if name.startswith("OP_")}


def tape_of(function: ca.Function) -> Tape:
    """The instructions of an SX ``function`` of inputs ``(x, u)`` with one dense output.

    The inputs are numbered as one vector: x's entries, then u's. The output's entries are
    numbered column-major (CasADi's order)."""
    if function.n_out() != 1 or not function.sparsity_out(0).is_dense():
        raise ValueError(f"{function.name()}: one dense output expected")
    offsets = [0]
    for i in range(function.n_in()):
        offsets.append(offsets[-1] + function.numel_in(i))
    instructions = []
    for k in range(function.n_instructions()):
        op = _NAMES[function.instruction_id(k)]
        inputs = tuple(int(i) for i in function.instruction_input(k))
        outputs = [int(o) for o in function.instruction_output(k)]
        constant = 0.0
        if op == "INPUT":
            # (input index, entry) -> the entry of the stacked (x, u) vector
            inputs = (offsets[inputs[0]] + inputs[1],)
        if op == "OUTPUT":
            # (output index, entry) of the only output -> the entry
            output = outputs[1]
        else:
            output = outputs[0]
        if op == "CONST":
            constant = float(function.instruction_constant(k))
        instructions.append(Instruction(op=op, inputs=inputs, output=output,
                                        constant=constant))
    return Tape(n_in=offsets[-1], n_out=function.numel_out(0),
                shape_out=(int(function.size_out(0)[0]), int(function.size_out(0)[1])),
                slots=int(function.sz_w()),
                instructions=tuple(instructions))
