"""What the IR's arithmetic operators mean, for every backend (NumPy, CasADi, folding)."""

import operator

BINARY_OPERATIONS = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
}
